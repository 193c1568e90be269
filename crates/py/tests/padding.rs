//! The padded engine behind `softctl.Mpc` is, to the last bit, the shipped controller
//! of the problem's own sizes.

use _softctl::mpc::{build, Problem, Signal};
use nalgebra::{SMatrix, SVector};
use softctl_mpc::{AnkleMpc, GrubMpc, Limits, LinearModel, MpcSettings, Preview, Scaling, Weights};
use softctl_plant::grub::Grub;
use softctl_plant::{linearize, zoh};

/// The Grub's MPC (4 states, 2 inputs, 1 output, N = 20, rate and soft limits),
/// through the padded engine, is the shipped `GrubMpc` to the last bit over a
/// closed loop with setpoint steps.
#[test]
fn the_padded_engine_is_the_controller_of_the_problems_own_size() {
    let grub = Grub::default();
    let x_op = SVector::<f64, 4>::new(0.0, 0.0, 40_000.0, 40_000.0);
    let lin = linearize(&grub, 0.0, &x_op, &SVector::from([40_000.0, 40_000.0]));
    let dis = zoh(&lin, 0.02);
    let c = SMatrix::<f64, 1, 4>::new(0.0, 1.0, 0.0, 0.0);
    let p = Problem {
        nx: 4,
        nu: 2,
        ny: 1,
        horizon: 20,
        control_horizon: 8,
        a: dis.a.transpose().as_slice().to_vec(),
        b: dis.b.transpose().as_slice().to_vec(),
        c: c.as_slice().to_vec(),
        q: vec![100.0],
        q_terminal: Some(vec![400.0]),
        r: vec![1e-12, 0.0, 0.0, 1e-12],
        r_du: vec![1e-9, 0.0, 0.0, 1e-9],
        u_min: vec![0.0, 0.0],
        u_max: vec![137_895.0, 137_895.0],
        du_max: vec![8_000.0, 8_000.0],
        y_min: vec![-0.5],
        y_max: vec![0.5],
        soft_linear: 1e4,
        soft_quadratic: 1.0,
        input_scale: vec![1000.0, 1000.0],
        output_scale: vec![1.0],
        max_iter: 500,
    };
    let mut engine = build(&p, "embedded").unwrap();
    let model = LinearModel::from_discrete(&dis, c);
    let weights = Weights {
        q: SMatrix::from_element(100.0),
        q_terminal: Some(SMatrix::from_element(400.0)),
        r: SMatrix::from_diagonal_element(1e-12),
        r_delta: SMatrix::from_diagonal_element(1e-9),
    };
    let limits = Limits {
        u_min: SVector::zeros(),
        u_max: SVector::repeat(137_895.0),
        du_max: SVector::repeat(8_000.0),
        y_min: SVector::from([-0.5]),
        y_max: SVector::from([0.5]),
        soft_linear: 1e4,
        soft_quadratic: 1.0,
    };
    let settings = MpcSettings {
        control_horizon: Some(8),
        ..MpcSettings::default()
    };
    let mut exact = Box::new(
        GrubMpc::new(
            &model,
            &weights,
            &limits,
            &Scaling::inputs(1000.0),
            &settings,
        )
        .unwrap(),
    );
    let (mut x, mut u) = (x_op - x_op, SVector::<f64, 2>::zeros());
    let mut got = [0.0; 2];
    for t in 0..200 {
        let target = [0.3, -0.2, 0.6][t / 70];
        let reference = vec![target; 20];
        let d = dis.d.as_slice().repeat(20);
        let info = engine.step(
            x.as_slice(),
            u.as_slice(),
            Signal::Sequence(&reference),
            Signal::Sequence(&d),
            &mut got,
        );
        let step = exact.step(
            &x,
            &u,
            Preview::Held(SVector::from([target])),
            Preview::Held(dis.d),
        );
        assert_eq!(info, step.info, "t {t}");
        assert_eq!(got[0].to_bits(), step.u[0].to_bits(), "t {t}");
        assert_eq!(got[1].to_bits(), step.u[1].to_bits(), "t {t}");
        x = dis.a * x + dis.b * step.u + dis.d;
        u = step.u;
    }
    let qp = engine.qp();
    assert_eq!((qp.n, qp.m), (exact.qp().n, exact.qp().m));
    for i in 0..qp.n {
        assert_eq!(qp.g[i].to_bits(), exact.qp().f[i].to_bits());
        for j in 0..qp.n {
            assert_eq!(qp.h[i * qp.n + j].to_bits(), exact.qp().h[i][j].to_bits());
        }
    }
}

/// A 2-state, 1-input, 1-output problem (states 2 → 4, outputs 1 → 2, horizon
/// 10 → 200, decision capacity 11 → 52) is the shipped `AnkleMpc` to the bit.
#[test]
fn padding_every_size_changes_no_bit() {
    let a = [0.95, 0.08, -0.4, 0.7];
    let b = [0.02, 0.3];
    let p = Problem {
        nx: 2,
        nu: 1,
        ny: 1,
        horizon: 10,
        control_horizon: 10,
        a: a.to_vec(),
        b: b.to_vec(),
        c: vec![1.0, 0.0],
        q: vec![50.0],
        q_terminal: None,
        r: vec![0.01],
        r_du: vec![0.2],
        u_min: vec![-2.0],
        u_max: vec![3.0],
        du_max: vec![0.4],
        y_min: vec![-0.2],
        y_max: vec![0.25],
        soft_linear: 1e3,
        soft_quadratic: 10.0,
        input_scale: vec![1.0],
        output_scale: vec![1.0],
        max_iter: 500,
    };
    let mut engine = build(&p, "embedded").unwrap();
    let model = LinearModel {
        a: SMatrix::<f64, 2, 2>::from_row_slice(&a),
        b: SMatrix::<f64, 2, 1>::from_row_slice(&b),
        c: SMatrix::<f64, 1, 2>::new(1.0, 0.0),
    };
    let weights = Weights::diagonal(
        SVector::from([50.0]),
        SVector::from([0.01]),
        SVector::from([0.2]),
    );
    let limits = Limits {
        u_min: SVector::from([-2.0]),
        u_max: SVector::from([3.0]),
        du_max: SVector::from([0.4]),
        y_min: SVector::from([-0.2]),
        y_max: SVector::from([0.25]),
        soft_linear: 1e3,
        soft_quadratic: 10.0,
    };
    let mut exact = AnkleMpc::new(
        &model,
        &weights,
        &limits,
        &Scaling::default(),
        &MpcSettings::default(),
    )
    .unwrap();
    let (mut x, mut u) = (SVector::<f64, 2>::new(0.1, 0.0), SVector::<f64, 1>::zeros());
    let mut got = [0.0];
    let (mut plan_u, mut plan_y) = ([0.0; 10], [0.0; 10]);
    for t in 0..120 {
        let reference: [f64; 10] = core::array::from_fn(|k| 0.3 * (0.05 * (t + k) as f64).sin());
        let info = engine.step(
            x.as_slice(),
            u.as_slice(),
            Signal::Sequence(&reference),
            Signal::Held(&[0.001, -0.002]),
            &mut got,
        );
        let sp: [SVector<f64, 1>; 10] = core::array::from_fn(|k| SVector::from([reference[k]]));
        let dv = SVector::from([0.001, -0.002]);
        let step = exact.step(&x, &u, Preview::Sequence(&sp), Preview::Held(dv));
        assert_eq!(info, step.info, "t {t}");
        assert_eq!(got[0].to_bits(), step.u[0].to_bits(), "t {t}");
        let qp = engine.qp();
        for i in 0..qp.n {
            assert_eq!(
                qp.g[i].to_bits(),
                exact.qp().f[i].to_bits(),
                "g t {t} i {i}"
            );
            for j in 0..qp.n {
                assert_eq!(
                    qp.h[i * qp.n + j].to_bits(),
                    exact.qp().h[i][j].to_bits(),
                    "h {i} {j}"
                );
            }
        }
        engine.plan(&mut plan_u, &mut plan_y);
        for k in 0..10 {
            assert_eq!(
                plan_u[k].to_bits(),
                exact.planned_input(k)[0].to_bits(),
                "t {t} k {k}"
            );
            assert_eq!(
                plan_y[k].to_bits(),
                exact.predicted_output(k + 1)[0].to_bits()
            );
        }
        x = model.a * x + model.b * step.u + dv;
        u = step.u;
    }
}
