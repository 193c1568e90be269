//! The MPC's prediction model against the truth: the exact zero-order hold of a
//! plant's affine form at the current state predicts the RK4-simulated truth one
//! control period ahead with an error that falls as dt² (the model is exact at the
//! point; only the state dependence of A(x) and the gravity term is neglected).

use nalgebra::SVector;
use softctl_plant::grub::Grub;
use softctl_plant::king_louie::{KingLouie, INPUTS, STATES};
use softctl_plant::units::PA_PER_PSI;
use softctl_plant::{linearize, simulate_hold, zoh, ContinuousAffine, Plant};

fn one_step_error<P, const NX: usize, const NU: usize>(
    plant: &P,
    model: &ContinuousAffine<NX, NU>,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    dt: f64,
) -> f64
where
    P: Plant<NX, NU>,
{
    let truth = simulate_hold(plant, 0.0, x, u, dt, 200);
    let predicted = zoh(model, dt).step(x, u);
    (truth - predicted).abs().max()
}

#[test]
fn grub_prediction_error_is_second_order_in_the_sample_time() {
    let g = Grub::default();
    let x = SVector::from([0.4, 0.3, 8.0 * PA_PER_PSI, 5.0 * PA_PER_PSI]);
    let u = SVector::from([12.0 * PA_PER_PSI, 3.0 * PA_PER_PSI]);
    let model = g.paper_form(&x);
    let (e1, e2) = (
        one_step_error(&g, &model, &x, &u, 0.02),
        one_step_error(&g, &model, &x, &u, 0.01),
    );
    let order = (e1 / e2).log2();
    assert!(order > 1.8, "observed order {order} ({e1} → {e2})");
    // The Taylor model also captures G's slope: third order.
    let lin = linearize(&g, 0.0, &x, &u);
    let (l1, l2) = (
        one_step_error(&g, &lin, &x, &u, 0.02),
        one_step_error(&g, &lin, &x, &u, 0.01),
    );
    assert!(
        (l1 / l2).log2() > 2.7,
        "Taylor model order {}",
        (l1 / l2).log2()
    );
    assert!(l2 < e2);
}

#[test]
fn king_louie_prediction_error_is_second_order_in_the_sample_time() {
    let mut arm = KingLouie::default();
    arm.set_payload(1.0);
    let mut x = SVector::<f64, STATES>::zeros();
    for i in 0..4 {
        x[i] = 0.3 * (i as f64 - 1.5);
        x[4 + i] = 0.2 * (i as f64) - 0.3;
        x[8 + i] = (6.0 + i as f64) * PA_PER_PSI;
        x[12 + i] = (4.0 + 0.5 * i as f64) * PA_PER_PSI;
    }
    let u = SVector::<f64, INPUTS>::from_fn(|k, _| (3.0 + 1.5 * k as f64) * PA_PER_PSI);
    let model = arm.paper_form(&x);
    // Joint 4 is light against the public stiffness and damping: its fastest mode is
    // K_d/M₄₄ ≈ 300 1/s, so the asymptotic regime needs dt ≪ 3 ms (the public
    // controller runs at 300 Hz).
    let (e1, e2) = (
        one_step_error(&arm, &model, &x, &u, 0.001),
        one_step_error(&arm, &model, &x, &u, 0.0005),
    );
    let order = (e1 / e2).log2();
    assert!(order > 1.8, "observed order {order} ({e1} → {e2})");
}
