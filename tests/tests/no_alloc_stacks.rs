//! The whole control step of each stack — sensing, model form, adaptation, exact
//! zero-order hold, MPC solve — composed from the `no_std` crates exactly as an
//! embedded loop would, runs 10 000 times without one heap allocation (a counting
//! global allocator), with the plant simulated alongside outside the counted region.

// A global allocator can only be written with `unsafe`: this file forwards to the
// system allocator and counts, nothing more.
#![allow(unsafe_code)]

use nalgebra::{SMatrix, SVector, Vector1, Vector2, Vector4};
use softctl_adapt::mrac::{Mrac, MracSettings, OmegaPath};
use softctl_adapt::pid::{Pid, PidSettings};
use softctl_adapt::regressor::{grub as grub_regressor, king_louie as kl_regressor};
use softctl_mpc::coupling_torque::CouplingTorqueMpc;
use softctl_mpc::{GrubMpc, Limits, MpcSettings, Preview, Scaling, Weights};
use softctl_plant::king_louie::{CouplingSplit, KingLouie, STATES};
use softctl_plant::units::PA_PER_PSI;
use softctl_plant::{rk4_step, Plant};
use softctl_tests::GrubProblem;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn psi2() -> f64 {
    PA_PER_PSI * PA_PER_PSI
}

#[test]
fn the_grub_mrac_mpc_step_never_allocates() {
    let h = 0.05;
    let problem = GrubProblem::new(h, 2.0);
    let (grub, f) = (problem.grub, problem.drift_map);
    let (model, weights, limits) = (problem.model, problem.weights, problem.limits);
    let p_max = grub.params.joint.p_max;
    let mut mpc = GrubMpc::new(
        &model,
        &weights,
        &limits,
        &Scaling::inputs(PA_PER_PSI),
        &MpcSettings::default(),
    )
    .unwrap();
    let mut mrac: Mrac<6, 1> = Mrac::new(MracSettings {
        dt: h,
        alpha: Vector1::new(5.0),
        gamma: SMatrix::repeat(1e-3),
        path: OmegaPath::PredictionModel,
        ..MracSettings::default()
    })
    .unwrap();
    let mut pid = Pid::new(PidSettings {
        dt: h,
        output_min: -p_max,
        output_max: p_max,
        ..PidSettings::default()
    })
    .unwrap();
    let mut x = Vector4::new(0.0, 0.0, 5.0 * PA_PER_PSI, 5.0 * PA_PER_PSI);
    let mut u = Vector2::repeat(5.0 * PA_PER_PSI);
    let mut q_last = 0.0;
    let mut optimal = 0;
    let before = allocations();
    for k in 0..10_000 {
        let goal = if (k / 100) % 2 == 0 { 0.3 } else { -0.2 };
        // Sensing: angle and pressures; velocity by backward difference; a NaN now and then.
        let q = if k % 997 == 0 { f64::NAN } else { x[1] };
        let qd = if q.is_finite() { (q - q_last) / h } else { 0.0 };
        if q.is_finite() {
            q_last = q;
        }
        let xh = Vector4::new(qd, q, x[2], x[3]);
        // Adaptation (Eq 8–11) on the paper's regressor, then the MPC with −Ω (Eq 7).
        let form = grub.paper_form(&xh);
        let out = mrac.step(
            &Vector1::new(goal),
            &Vector1::new(q),
            &grub_regressor(&form, &xh),
        );
        let mut drift = form.d;
        drift[0] += mrac.path().drift_offset(out.omega[0]);
        let step = mpc.step(&xh, &u, Preview::Held(out.q_ref), Preview::Held(f * drift));
        optimal += usize::from(step.info.status.is_optimal());
        let _ = pid.step(goal, q);
        u = step.u;
        assert!(u.iter().all(|p| p.is_finite()));
        // The plant, held over the sample.
        for _ in 0..10 {
            x = rk4_step(&grub, 0.0, &x, &grub.saturate(&u), h / 10.0);
        }
    }
    assert_eq!(allocations() - before, 0, "the control step allocated");
    assert!(optimal > 9_900, "only {optimal} optimal steps");
}

#[test]
fn the_king_louie_coupling_torque_step_never_allocates() {
    let mut arm = KingLouie::default();
    arm.set_payload(1.0);
    let h = 0.01;
    let mut x = SVector::<f64, STATES>::zeros();
    for i in 0..4 {
        x[8 + i] = 5.0 * PA_PER_PSI;
        x[12 + i] = 5.0 * PA_PER_PSI;
    }
    let weights = [Weights::diagonal(
        Vector1::new(50.0),
        Vector2::repeat(1e-3 / psi2()),
        Vector2::repeat(100.0 / psi2()),
    ); 3];
    let p_max = 20.0 * PA_PER_PSI;
    let limits = [Limits {
        u_min: Vector2::zeros(),
        u_max: Vector2::repeat(p_max),
        du_max: Vector2::repeat(0.6 * PA_PER_PSI),
        ..Limits::default()
    }; 3];
    let settings = MpcSettings {
        control_horizon: Some(5),
        ..MpcSettings::default()
    };
    let form0 = arm.coupling_form(&x, CouplingSplit::QuasiStatic);
    let mut ct: CouplingTorqueMpc<3, 30, 10, 8> = CouplingTorqueMpc::new(
        [1, 2, 3],
        h,
        &form0,
        &x,
        &weights,
        &limits,
        &Scaling::inputs(PA_PER_PSI),
        &settings,
    )
    .unwrap();
    let mut mrac: Mrac<10, 3> = Mrac::new(MracSettings {
        dt: h,
        gamma: SMatrix::repeat(3e-5),
        ..MracSettings::default()
    })
    .unwrap();
    let mut u = SVector::<f64, 8>::repeat(5.0 * PA_PER_PSI);
    let goals = SVector::<f64, 3>::new(0.3, -0.2, 0.1);
    let before = allocations();
    for _ in 0..10_000 {
        let q = SVector::<f64, 3>::new(x[5], x[6], x[7]);
        let omega = mrac
            .step(&goals, &q, &kl_regressor(&arm.paper_form(&x), &x))
            .omega;
        let form = arm.coupling_form(&x, CouplingSplit::QuasiStatic);
        let setpoints = [0, 1, 2].map(|l| Preview::Held(Vector1::new(goals[l])));
        // −Ω in the q̈ row (Eq 7), held over one sample: −Ω h on q̇, −Ω h²/2 on q.
        let offsets =
            [0, 1, 2].map(|l| Vector4::new(-omega[l] * h, -omega[l] * h * h / 2.0, 0.0, 0.0));
        let step = ct.step(&form, &x, &u, &setpoints, &offsets);
        u = step.u;
        assert!(u.iter().all(|p| p.is_finite()));
        // The distal joints' fastest modes are ≈1e3 1/s: RK4 at 1 ms.
        for _ in 0..10 {
            x = rk4_step(&arm, 0.0, &x, &arm.saturate(&u), h / 10.0);
        }
    }
    assert_eq!(allocations() - before, 0, "the control step allocated");
    // The arm moved toward its goals (the stack is live, not idling).
    assert!((x[5] - 0.3).abs() < 0.2, "q2 = {}", x[5]);
}
