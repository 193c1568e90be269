//! End-to-end tests across the softctl crates live in `tests/tests/`; this library
//! holds the problem setups they share.

use nalgebra::SMatrix;
use softctl_adapt::stacks::grub::{GrubMpcSettings, GrubProblem as ShippedProblem};
use softctl_mpc::{Limits, LinearModel, MpcSettings, Scaling, Weights};
use softctl_plant::grub::{Grub, GrubParams, PAPER_PAYLOAD_KG};

/// The Grub's MPC problem exactly as the shipped nominal stack poses it
/// (`softctl_adapt::stacks::grub::GrubProblem` of the default settings), with the
/// sample time and the soft joint limits chosen by the test, and the truth Grub
/// (paper A's 3 lb) it controls.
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
    /// The MPC's settings.
    pub settings: MpcSettings,
}

impl GrubProblem {
    /// The shipped problem at sample time `h` with its soft joint limits at `±y_bound`
    /// rad (the shipped stack has them at the joint's ±120°; a test brings them closer
    /// so that they are active).
    pub fn new(h: f64, y_bound: f64) -> Self {
        let p = ShippedProblem::new(&GrubMpcSettings {
            dt: h,
            ..GrubMpcSettings::default()
        });
        GrubProblem {
            grub: Grub::new(GrubParams {
                payload: PAPER_PAYLOAD_KG,
                ..GrubParams::default()
            }),
            model: p.model,
            drift_map: p.drift_map,
            weights: p.weights,
            limits: Limits {
                y_min: nalgebra::Vector1::new(-y_bound),
                y_max: nalgebra::Vector1::new(y_bound),
                ..p.limits
            },
            scaling: p.scaling,
            settings: p.mpc,
        }
    }
}
