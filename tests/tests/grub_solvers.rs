//! The Grub in closed loop under MPC, solved twice per tick: by the embedded active-set
//! solver (which drives the plant) and by Clarabel on the same problem. Across a run
//! of steps with box, rate and soft joint limits active, the two first moves agree to
//! 1e-6 of the input range, and the embedded solver never leaves its limits.

use nalgebra::{Vector1, Vector2, Vector4};
use softctl_mpc::clarabel_backend::ClarabelQp;
use softctl_mpc::{GrubMpc, Limits, Mpc, Preview};
use softctl_plant::units::{deg_to_rad, PA_PER_PSI};
use softctl_plant::{simulate_hold, Plant};
use softctl_tests::GrubProblem;

#[test]
fn embedded_and_clarabel_agree_along_a_closed_loop_run() {
    let h = 0.05;
    let problem = GrubProblem::new(h, deg_to_rad(25.0));
    let (grub, f) = (problem.grub, problem.drift_map);
    let (model, weights, scaling) = (problem.model, problem.weights, problem.scaling);
    let limits = Limits {
        soft_quadratic: 1e2,
        ..problem.limits
    };
    let p_max = grub.params.joint.p_max;
    let settings = problem.settings;
    let mut embedded = GrubMpc::new(&model, &weights, &limits, &scaling, &settings).unwrap();
    let mut reference: Mpc<4, 2, 1, 20, 21, 58, ClarabelQp<21, 58>> = Mpc::with_solver(
        &model,
        &weights,
        &limits,
        &scaling,
        &settings,
        ClarabelQp::new(),
    )
    .unwrap();

    let goals = [0.0, 20.0, -20.0, 24.0];
    let mut x = Vector4::new(0.0, 0.0, 5.0 * PA_PER_PSI, 5.0 * PA_PER_PSI);
    let mut u_prev = Vector2::repeat(5.0 * PA_PER_PSI);
    let (mut worst, mut rate_active, mut box_active) = (0.0f64, 0, 0);
    let ticks = 240;
    for k in 0..ticks {
        let goal = Vector1::new(deg_to_rad(goals[k * goals.len() / ticks]));
        let d = f * grub.paper_form(&x).d;
        let e = embedded.step(&x, &u_prev, Preview::Held(goal), Preview::Held(d));
        let c = reference.step(&x, &u_prev, Preview::Held(goal), Preview::Held(d));
        assert!(e.info.status.is_optimal(), "tick {k}: {:?}", e.info);
        if c.info.status.is_optimal() {
            worst = worst.max((e.u - c.u).abs().max() / p_max);
        }
        for j in 0..2 {
            assert!(e.u[j] >= -1e-9 && e.u[j] <= p_max + 1e-9);
            assert!((e.u[j] - u_prev[j]).abs() <= 3.0 * PA_PER_PSI + 1e-6);
            rate_active += usize::from((e.u[j] - u_prev[j]).abs() > 3.0 * PA_PER_PSI - 1.0);
            box_active += usize::from(e.u[j] < 1.0 || e.u[j] > p_max - 1.0);
        }
        u_prev = e.u;
        x = simulate_hold(&grub, 0.0, &x, &grub.saturate(&e.u), h, 50);
    }
    assert!(worst <= 1e-6, "first moves differ by {worst} of the range");
    // The run exercises the constraints, not just the unconstrained optimum.
    assert!(
        rate_active > 10 && box_active > 10,
        "rate {rate_active}, box {box_active}"
    );
    // And it tracks: the last goal (24°, inside the 25° soft bound) is reached.
    assert!(
        (x[1] - deg_to_rad(24.0)).abs() < deg_to_rad(1.0),
        "q = {}",
        x[1]
    );
}
