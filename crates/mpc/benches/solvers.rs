//! Embedded solver and Clarabel side by side on the same QPs.
//!
//! Each benchmark first records a closed-loop run of the embedded controller (state,
//! previous input, setpoints per step), then times one control step per iteration,
//! cycling through the recorded steps, for both solvers. The embedded solver warm-
//! starts from the previous step as it would on the robot; Clarabel is an
//! interior-point method and has no warm start, but reuses its factorisation
//! structure (in-place updates). Clarabel runs twice: as the reference the tests use
//! (every entry stored, tolerances 1e-11) and as its users would set it up (only the
//! true nonzeros, its default tolerances) — the fair baseline for the ratio.
//!
//! `cargo bench -p softctl-mpc --features clarabel`

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{SMatrix, SVector, Vector1, Vector2, Vector4};
use softctl_mpc::clarabel_backend::ClarabelQp;
use softctl_mpc::coupling_torque::CouplingTorqueMpc;
use softctl_mpc::{Limits, LinearModel, Mpc, MpcSettings, Preview, Scaling, Weights};
use softctl_plant::{grub::Grub, king_louie::KingLouie, pam_linear::PamLinear, zoh};
use std::hint::black_box;
use std::time::Duration;

const P_MAX: f64 = 137_895.0;

type Step<const NX: usize, const NU: usize, const NY: usize, const N: usize> =
    (SVector<f64, NX>, SVector<f64, NU>, [SVector<f64, NY>; N]);

/// Records `steps` closed-loop steps of `mpc` on its own model, with setpoints from
/// `reference(t)`.
fn record<
    const NX: usize,
    const NU: usize,
    const NY: usize,
    const N: usize,
    const NZ: usize,
    const NM: usize,
>(
    mpc: &mut Mpc<NX, NU, NY, N, NZ, NM>,
    model: &LinearModel<NX, NU, NY>,
    d: &SVector<f64, NX>,
    steps: usize,
    reference: impl Fn(usize) -> [SVector<f64, NY>; N],
) -> (Vec<Step<NX, NU, NY, N>>, f64) {
    let (mut x, mut u) = (SVector::zeros(), SVector::zeros());
    let mut out = Vec::new();
    let mut active = 0;
    for t in 0..steps {
        let s = reference(t);
        out.push((x, u, s));
        let r = mpc.step(&x, &u, Preview::Sequence(&s), Preview::Held(*d));
        active += (mpc.solver().active_count() > 0) as usize;
        u = r.u;
        x = model.a * x + model.b * u + d;
    }
    (out, active as f64 / steps as f64)
}

fn bench_pair<
    const NX: usize,
    const NU: usize,
    const NY: usize,
    const N: usize,
    const NZ: usize,
    const NM: usize,
>(
    c: &mut Criterion,
    name: &str,
    model: &LinearModel<NX, NU, NY>,
    weights: &Weights<NU, NY>,
    limits: &Limits<NU, NY>,
    scaling: &Scaling<NU, NY>,
    d: SVector<f64, NX>,
    reference: impl Fn(usize) -> [SVector<f64, NY>; N],
) {
    let settings = MpcSettings::default();
    let mut emb =
        Mpc::<NX, NU, NY, N, NZ, NM>::new(model, weights, limits, scaling, &settings).unwrap();
    let (steps, share) = record(&mut emb, model, &d, 400, reference);
    let mut cla = Mpc::<NX, NU, NY, N, NZ, NM, ClarabelQp<NZ, NM>>::with_solver(
        model,
        weights,
        limits,
        scaling,
        &settings,
        ClarabelQp::new(),
    )
    .unwrap();
    // Clarabel as its users would set it up: the true nonzeros, default tolerances.
    let mut fair = Mpc::<NX, NU, NY, N, NZ, NM, ClarabelQp<NZ, NM>>::with_solver(
        model,
        weights,
        limits,
        scaling,
        &settings,
        ClarabelQp::with_clarabel_defaults(),
    )
    .unwrap();
    eprintln!(
        "{name}: constraints active in {:.0} % of the recorded steps",
        100.0 * share
    );
    let mut g = c.benchmark_group(name);
    let mut i = 0;
    g.bench_function("embedded", |b| {
        b.iter(|| {
            let (x, u, s) = &steps[i % steps.len()];
            i += 1;
            black_box(emb.step(x, u, Preview::Sequence(s), Preview::Held(d)))
        })
    });
    let mut i = 0;
    g.bench_function("clarabel", |b| {
        b.iter(|| {
            let (x, u, s) = &steps[i % steps.len()];
            i += 1;
            black_box(cla.step(x, u, Preview::Sequence(s), Preview::Held(d)))
        })
    });
    let mut i = 0;
    g.bench_function("clarabel sparse, default tolerances", |b| {
        b.iter(|| {
            let (x, u, s) = &steps[i % steps.len()];
            i += 1;
            black_box(fair.step(x, u, Preview::Sequence(s), Preview::Held(d)))
        })
    });
    g.finish();
}

fn joint_weights() -> Weights<2, 1> {
    Weights {
        q: SMatrix::from_element(100.0),
        q_terminal: Some(SMatrix::from_element(500.0)),
        r: SMatrix::from_diagonal_element(1e-12),
        r_delta: SMatrix::from_diagonal_element(1e-9),
    }
}

fn pressure_limits(rate: f64, joint_limit: f64) -> Limits<2, 1> {
    Limits {
        u_min: SVector::zeros(),
        u_max: SVector::repeat(P_MAX),
        du_max: SVector::repeat(rate),
        y_min: Vector1::new(-joint_limit),
        y_max: Vector1::new(joint_limit),
        ..Limits::default()
    }
}

fn steps_between(t: usize, a: f64, b: f64) -> f64 {
    if (t / 100).is_multiple_of(2) {
        a
    } else {
        b
    }
}

fn grub(c: &mut Criterion) {
    let dis = zoh(&Grub::default().paper_form(&Vector4::zeros()), 0.02);
    let model = LinearModel::from_discrete(&dis, SMatrix::<f64, 1, 4>::new(0.0, 1.0, 0.0, 0.0));
    bench_pair::<4, 2, 1, 20, 41, 78>(
        c,
        "grub N=20 Nu=20",
        &model,
        &joint_weights(),
        &pressure_limits(8_000.0, 1.2),
        &Scaling::inputs(1000.0),
        dis.d,
        |t| core::array::from_fn(|_| Vector1::new(steps_between(t, 0.6, -0.4))),
    );
}

fn ankle(c: &mut Criterion) {
    let dis = zoh(&PamLinear::SINGLE.state_space(), 0.1);
    let model = LinearModel::from_discrete(&dis, SMatrix::<f64, 1, 2>::new(1.0, 0.0));
    let limits = Limits {
        u_min: Vector1::new(0.0),
        u_max: Vector1::new(10.0),
        du_max: Vector1::new(1.0),
        y_min: Vector1::new(0.0),
        y_max: Vector1::new(10.0),
        ..Limits::default()
    };
    let weights = Weights::diagonal(Vector1::new(1.0), Vector1::new(0.0), Vector1::new(20.0));
    bench_pair::<2, 1, 1, 10, 11, 29>(
        c,
        "ankle muscle N=10",
        &model,
        &weights,
        &limits,
        &Scaling::default(),
        SVector::zeros(),
        |t| core::array::from_fn(|k| Vector1::new(5.0 + 4.5 * (0.05 * (t + k + 1) as f64).sin())),
    );
}

fn tiny(c: &mut Criterion) {
    // A fixed pseudo-random 10-state, 4-input system (TinyMPC's benchmark size).
    let mut seed = 12345u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let a = SMatrix::<f64, 10, 10>::from_fn(|i, j| (i == j) as u8 as f64 + 0.05 * rnd());
    let b = SMatrix::<f64, 10, 4>::from_fn(|_, _| 0.1 * rnd());
    let model = LinearModel {
        a,
        b,
        c: SMatrix::identity(),
    };
    let weights = Weights::diagonal(SVector::repeat(1.0), SVector::repeat(0.1), SVector::zeros());
    let limits = Limits::input_box(SVector::repeat(-3.0), SVector::repeat(3.0));
    let targets: [SVector<f64, 10>; 2] = [
        SVector::repeat(4.0),
        SVector::from_fn(|i, _| if i % 2 == 0 { -3.0 } else { 2.0 }),
    ];
    bench_pair::<10, 4, 10, 10, 40, 0>(
        c,
        "tinympc size 10x4 N=10",
        &model,
        &weights,
        &limits,
        &Scaling::default(),
        SVector::zeros(),
        |t| [targets[(t / 50) % 2]; 10],
    );
}

fn king_louie(c: &mut Criterion) {
    let arm = KingLouie::default();
    let dt = 0.05;
    let settings = MpcSettings::default();
    let scaling = Scaling::inputs(1000.0);
    let w = [joint_weights(); 3];
    let l = [pressure_limits(10_000.0, 2.0944); 3];
    let mut x = SVector::<f64, 16>::from_fn(|i, _| if i >= 8 { 30_000.0 } else { 0.0 });
    let mut u = SVector::<f64, 8>::repeat(30_000.0);
    let mut ct = CouplingTorqueMpc::<3, 10, 21, 38>::new(
        [1, 2, 3],
        dt,
        &arm.paper_form(&x),
        &x,
        &w,
        &l,
        &scaling,
        &settings,
    )
    .unwrap();
    // Record arm states of a closed-loop run on the truth model (targets switch).
    let mut states = Vec::new();
    for t in 0..200 {
        let targets = if (t / 50) % 2 == 0 {
            [0.3, -0.2, 0.25]
        } else {
            [-0.1, 0.3, -0.2]
        };
        let form = arm.paper_form(&x);
        states.push((x, u, targets, form));
        let sp = targets.map(|v| Preview::Held(Vector1::new(v)));
        u = ct.step(&form, &x, &u, &sp, &[SVector::zeros(); 3]).u;
        x = softctl_plant::simulate_hold(&arm, 0.0, &x, &u, dt, 50);
    }
    let mut i = 0;
    let mut g = c.benchmark_group("king louie CT-MPC 3 joints N=10");
    // One control step given the arm's model at the state (the plant's
    // `paper_form` is timed separately below): decompose, ZOH, condense, solve.
    g.bench_function("embedded", |b| {
        b.iter(|| {
            let (x, u, targets, form) = &states[i % states.len()];
            i += 1;
            let sp = targets.map(|v| Preview::Held(Vector1::new(v)));
            black_box(ct.step(form, x, u, &sp, &[SVector::zeros(); 3]))
        })
    });
    let mut i = 0;
    g.bench_function("arm paper_form alone", |b| {
        b.iter(|| {
            let (x, ..) = &states[i % states.len()];
            i += 1;
            black_box(arm.paper_form(x))
        })
    });
    // The same per-joint QPs on Clarabel: condense as above, solve with Clarabel.
    let mut cla: Vec<Mpc<4, 2, 1, 10, 21, 38, ClarabelQp<21, 38>>> = (0..3)
        .map(|k| {
            let dis = zoh(
                &softctl_mpc::coupling_torque::joint_model(
                    &arm.paper_form(&states[0].0),
                    &states[0].0,
                    k + 1,
                ),
                dt,
            );
            let model =
                LinearModel::from_discrete(&dis, softctl_mpc::coupling_torque::joint_output());
            Mpc::with_solver(&model, &w[k], &l[k], &scaling, &settings, ClarabelQp::new()).unwrap()
        })
        .collect();
    let mut i = 0;
    g.bench_function("clarabel", |b| {
        b.iter(|| {
            let (x, u, targets, form) = &states[i % states.len()];
            i += 1;
            for (k, mpc) in cla.iter_mut().enumerate() {
                let j = k + 1;
                let dis = zoh(&softctl_mpc::coupling_torque::joint_model(form, x, j), dt);
                mpc.set_model(&LinearModel::from_discrete(
                    &dis,
                    softctl_mpc::coupling_torque::joint_output(),
                ))
                .unwrap();
                let s = softctl_mpc::coupling_torque::joint_states(j);
                let xi = SVector::<f64, 4>::from_fn(|r, _| x[s[r]]);
                let up = Vector2::new(u[j], u[4 + j]);
                black_box(mpc.step(
                    &xi,
                    &up,
                    Preview::Held(Vector1::new(targets[k])),
                    Preview::Held(dis.d),
                ));
            }
        })
    });
    g.finish();
}

fn config() -> Criterion {
    Criterion::default()
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1))
        .sample_size(30)
}

criterion_group! {
    name = benches;
    config = config();
    targets = grub, ankle, king_louie, tiny
}
criterion_main!(benches);
