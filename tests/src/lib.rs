//! End-to-end tests across the softctl crates live in `tests/tests/`; this library
//! holds the problem setups they share.

use nalgebra::{Matrix1x4, SMatrix, Vector1, Vector2, Vector4};
use softctl_mpc::{Limits, LinearModel, Scaling, Weights};
use softctl_plant::discretize::expm_and_integral;
use softctl_plant::grub::Grub;
use softctl_plant::units::PA_PER_PSI;

/// The Grub's MPC problem as the CLI's nominal stack poses it: the paper's Eq 1 form
/// discretised exactly at sample `h`, output `q`, a 1° error weighing as much as a
/// 1.3 psi move, 0–20 psig box, 3 psi rate limit per sample, soft joint limits ±`y_bound`.
pub struct GrubProblem {
    /// The plant (paper A's 3 lb Grub).
    pub grub: Grub,
    /// The prediction model.
    pub model: LinearModel<4, 2, 1>,
    /// `∫₀ʰ e^{As} ds`: maps the continuous drift (gravity, −Ω) to the discrete one.
    pub drift_map: SMatrix<f64, 4, 4>,
    /// The cost weights.
    pub weights: Weights<2, 1>,
    /// Box, rate and soft output limits.
    pub limits: Limits<2, 1>,
    /// The solver works in psi.
    pub scaling: Scaling<2, 1>,
}

impl GrubProblem {
    /// The problem at sample time `h` with soft joint limits at `±y_bound` rad.
    pub fn new(h: f64, y_bound: f64) -> Self {
        let grub = Grub::default();
        let form0 = grub.paper_form(&Vector4::zeros());
        let (a_d, drift_map) = expm_and_integral(&form0.a, h);
        let psi2 = PA_PER_PSI * PA_PER_PSI;
        GrubProblem {
            model: LinearModel {
                a: a_d,
                b: drift_map * form0.b,
                c: Matrix1x4::new(0.0, 1.0, 0.0, 0.0),
            },
            drift_map,
            weights: Weights::diagonal(
                Vector1::new(500.0),
                Vector2::repeat(1e-3 / psi2),
                Vector2::repeat(0.1 / psi2),
            ),
            limits: Limits {
                u_min: Vector2::zeros(),
                u_max: Vector2::repeat(grub.params.joint.p_max),
                du_max: Vector2::repeat(3.0 * PA_PER_PSI),
                y_min: Vector1::new(-y_bound),
                y_max: Vector1::new(y_bound),
                ..Limits::default()
            },
            scaling: Scaling::inputs(PA_PER_PSI),
            grub,
        }
    }
}
