//! Model reference adaptive control coupled with MPC (paper A Eq 7–12).
//!
//! Per adapted joint `l` with `J` parameters:
//!
//! ```text
//! q̇_ref = α (q_goal − q_ref)                                            (8)
//! q_err = q_ref − q                                                      (9)
//! θ̇_j   = Γ_j Φ_j q_err − σ_j |q_err| θ_j    if |q_err| ≥ δ, else 0      (10)
//! Ω     = Σ_j θ_j Φ_j                                                    (11)
//! ```
//!
//! The dead-band `δ` is symmetric (the paper prints `q_err ≥ 1 deg`; a dead-band is read
//! as `|q_err|`) and configurable, 1° by default.
//!
//! # Discretisation at the controller rate `dt`
//! - Eq 8 is integrated exactly for a goal held over the sample:
//!   `q_ref ← q_goal + (q_ref − q_goal) e^{−α dt}` (stable for every `α dt`). With
//!   [`MracSettings::follow_goal`] `q_ref = q_goal`, as the paper does for sines.
//! - Eq 10 is integrated semi-implicitly: forward Euler for the adaptation term and
//!   backward Euler for the σ-leakage,
//!   `θ ← (θ + dt Γ Φ q_err) / (1 + dt σ |q_err|)`.
//!   For `σ = 0` this is forward Euler; for `σ > 0` the leakage can never overshoot
//!   (forward Euler would need `dt σ |q_err| < 2`), and its fixed point under a constant
//!   error, `θ = Γ Φ sgn(q_err)/σ`, is the continuous one.
//! - One [`Mrac::step`] at tick `k`: `q_err,k = q_ref,k − q_k`; θ updated with `Φ_k`;
//!   projection onto the bounds, if any; `Ω_k = Σ θ_{k+1} Φ_k`; then `q_ref,k+1`.
//!   The first step (or one after [`Mrac::reset`]) starts `q_ref` at the measured `q`.
//!
//! # Applying Ω ([`OmegaPath`])
//! - `PredictionModel` (Eq 7, the paper's method): the MPC predicts with
//!   `x_{k+1} = A x_k + B u_k + d − Ω`, i.e. the controller stack adds
//!   [`OmegaPath::drift_offset`] `= −Ω` to the joint's acceleration (q̈) row of the
//!   continuous drift `d` before discretising (Ω has the unit of Φ's entries times θ's;
//!   Φ of Eq 13–14 is in acceleration units). Constraints keep holding.
//! - `Input` (Eq 12, Lavretsky's): `u_mrac = u − Ω g`, [`OmegaPath::adjust_input`],
//!   with an input direction `g` the stack chooses. Sign: with Eq 9's `q_err = q_ref − q`
//!   and Eq 10's `+Γ Φ q_err`, Ω grows positive while the joint lags below its reference;
//!   Eq 7 then makes the MPC push harder in `+q`. For Eq 12 to push the same way, `−g`
//!   must drive `+q`: for an antagonistic joint `g = [−c, +c]` (raises `p⁺_des`, lowers
//!   `p⁻_des`), for a scalar input of gain `b` `g = −1/b`. Taken literally with `g = +1`
//!   the two variants would adapt in opposite directions.
//! - `Off`: nominal MPC; θ still adapts if the engine is stepped.
//!
//! # Projection
//! Optional box bounds on θ (beyond the paper: keeps θ bounded when a payload drops off);
//! after each update θ is clamped into `[theta_min, theta_max]` entry by entry.
//!
//! # Saving θ
//! With `serde` + `std`, `save_theta` and `load_theta` write and read θ as JSON, so
//! a trial starts from a saved `θ_{m=0}`.

use crate::error::{require, AdaptError, StepStatus};
use nalgebra::{SMatrix, SVector};

/// One degree, in radians: the paper's dead-band (Eq 10).
pub const PAPER_DEADBAND: f64 = core::f64::consts::PI / 180.0;

/// Where the controller stack applies Ω.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum OmegaPath {
    /// Nominal control: Ω is not applied.
    Off,
    /// Eq 7: `−Ω` in the MPC's prediction model (the paper's method; default).
    #[default]
    PredictionModel,
    /// Eq 12: `u_mrac = u − Ω g` on the controller's output.
    Input,
}

impl OmegaPath {
    /// What to add to the joint's acceleration row of the MPC drift `d`: `−Ω` for
    /// `PredictionModel`, else 0.
    pub fn drift_offset(self, omega: f64) -> f64 {
        match self {
            OmegaPath::PredictionModel => -omega,
            _ => 0.0,
        }
    }

    /// `u − Ω g` for `Input`, else `u` unchanged (see the module docs for `g`'s sign).
    pub fn adjust_input<const NU: usize>(
        self,
        u: &SVector<f64, NU>,
        omega: f64,
        direction: &SVector<f64, NU>,
    ) -> SVector<f64, NU> {
        match self {
            OmegaPath::Input => u - direction * omega,
            _ => *u,
        }
    }
}

/// Optional box bounds on θ.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ThetaBounds<const J: usize, const L: usize> {
    /// Lower bounds.
    pub min: SMatrix<f64, J, L>,
    /// Upper bounds.
    pub max: SMatrix<f64, J, L>,
}

/// MRAC settings for `L` joints with `J` parameters each.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MracSettings<const J: usize, const L: usize> {
    /// Controller sample time, s. Default 1/300 s (assumed: the public King Louie node's
    /// 300 Hz loop; paper A gives no rate).
    pub dt: f64,
    /// Reference-model rate α per joint, 1/s (Eq 8). Default 1 (assumed: paper A gives
    /// no values; a ≈1 s smoothing of step goals, slower than the joints' MPC).
    pub alpha: SVector<f64, L>,
    /// `q_ref = q_goal` (the paper's choice for sine goals). Default false.
    pub follow_goal: bool,
    /// Adaptation gains Γ (Eq 10). Default 1 (assumed: paper A tuned them by hand and
    /// gives no values).
    pub gamma: SMatrix<f64, J, L>,
    /// Leakage gains σ (Eq 10). Default 0.1 (assumed, as Γ).
    pub sigma: SMatrix<f64, J, L>,
    /// Dead-band δ on |q_err|, rad. Default 1° (paper A Eq 10).
    pub deadband: f64,
    /// Optional projection bounds. Default none (the paper has none).
    pub bounds: Option<ThetaBounds<J, L>>,
    /// How the stack applies Ω. Default Eq 7 (paper A).
    pub path: OmegaPath,
}

impl<const J: usize, const L: usize> Default for MracSettings<J, L> {
    fn default() -> Self {
        MracSettings {
            dt: 1.0 / 300.0,
            alpha: SVector::repeat(1.0),
            follow_goal: false,
            gamma: SMatrix::repeat(1.0),
            sigma: SMatrix::repeat(0.1),
            deadband: PAPER_DEADBAND,
            bounds: None,
            path: OmegaPath::PredictionModel,
        }
    }
}

impl<const J: usize, const L: usize> MracSettings<J, L> {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), AdaptError> {
        require(self.dt > 0.0 && self.dt.is_finite(), "dt", "finite and > 0")?;
        require(
            self.alpha.iter().all(|a| a.is_finite() && *a >= 0.0),
            "alpha",
            "finite and ≥ 0",
        )?;
        require(
            self.gamma.iter().all(|g| g.is_finite() && *g >= 0.0),
            "gamma",
            "finite and ≥ 0",
        )?;
        require(
            self.sigma.iter().all(|s| s.is_finite() && *s >= 0.0),
            "sigma",
            "finite and ≥ 0",
        )?;
        require(
            self.deadband.is_finite() && self.deadband >= 0.0,
            "deadband",
            "finite and ≥ 0",
        )?;
        if let Some(b) = &self.bounds {
            require(
                b.min
                    .iter()
                    .zip(b.max.iter())
                    .all(|(lo, hi)| !lo.is_nan() && !hi.is_nan() && lo <= hi),
                "bounds",
                "min ≤ max entry by entry",
            )?;
        }
        Ok(())
    }
}

/// One MRAC step's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MracOutput<const L: usize> {
    /// Ω per joint (Eq 11).
    pub omega: SVector<f64, L>,
    /// The reference used this tick.
    pub q_ref: SVector<f64, L>,
    /// Its rate `α (q_goal − q_ref)` (Eq 8), for a controller that feeds it forward.
    pub q_ref_rate: SVector<f64, L>,
    /// `q_ref − q` (Eq 9).
    pub q_err: SVector<f64, L>,
    /// Per joint, whether θ adapted (|q_err| ≥ δ).
    pub adapting: [bool; L],
    /// `HeldNonFinite` when an input was NaN or infinite (nothing changed, Ω is the last
    /// good one); `Saturated` when a projection bound was hit.
    pub status: StepStatus,
}

/// The MRAC engine for `L` joints with `J` parameters each; `(2 + 3L + JL)` floats of
/// state beyond its settings, no heap.
#[derive(Clone, Debug, PartialEq)]
pub struct Mrac<const J: usize, const L: usize> {
    settings: MracSettings<J, L>,
    decay: SVector<f64, L>,
    theta: SMatrix<f64, J, L>,
    q_ref: SVector<f64, L>,
    started: bool,
    last: MracOutput<L>,
}

impl<const J: usize, const L: usize> Mrac<J, L> {
    /// An engine with θ = 0.
    pub fn new(settings: MracSettings<J, L>) -> Result<Self, AdaptError> {
        Self::with_theta(settings, SMatrix::zeros())
    }

    /// An engine starting from a saved θ (e.g. `θ_{m=0}`).
    pub fn with_theta(
        settings: MracSettings<J, L>,
        theta: SMatrix<f64, J, L>,
    ) -> Result<Self, AdaptError> {
        settings.validate()?;
        if !theta.iter().all(|v| v.is_finite()) {
            return Err(AdaptError::NonFinite);
        }
        let decay = settings.alpha.map(|a| libm::exp(-a * settings.dt));
        Ok(Mrac {
            settings,
            decay,
            theta,
            q_ref: SVector::zeros(),
            started: false,
            last: MracOutput {
                omega: SVector::zeros(),
                q_ref: SVector::zeros(),
                q_ref_rate: SVector::zeros(),
                q_err: SVector::zeros(),
                adapting: [false; L],
                status: StepStatus::Ok,
            },
        })
    }

    /// The settings in force.
    pub fn settings(&self) -> &MracSettings<J, L> {
        &self.settings
    }

    /// Where the stack should apply Ω.
    pub fn path(&self) -> OmegaPath {
        self.settings.path
    }

    /// θ, one column per joint.
    pub fn theta(&self) -> &SMatrix<f64, J, L> {
        &self.theta
    }

    /// Replaces θ (ignored unless every entry is finite).
    pub fn set_theta(&mut self, theta: SMatrix<f64, J, L>) -> Result<(), AdaptError> {
        if !theta.iter().all(|v| v.is_finite()) {
            return Err(AdaptError::NonFinite);
        }
        self.theta = theta;
        Ok(())
    }

    /// The last output (Ω and friends).
    pub fn last(&self) -> &MracOutput<L> {
        &self.last
    }

    /// Restarts the reference model at the next measurement; θ is kept.
    pub fn reset(&mut self) {
        self.started = false;
    }

    /// One controller tick (see the module docs): goal, measured joint angles and the
    /// regressor Φ (one column per joint) in, Ω out. Does not allocate.
    pub fn step(
        &mut self,
        q_goal: &SVector<f64, L>,
        q: &SVector<f64, L>,
        phi: &SMatrix<f64, J, L>,
    ) -> MracOutput<L> {
        let finite = q_goal.iter().all(|v| v.is_finite())
            && q.iter().all(|v| v.is_finite())
            && phi.iter().all(|v| v.is_finite());
        if !finite {
            return self.held();
        }
        let s = &self.settings;
        if !self.started || s.follow_goal {
            self.q_ref = if s.follow_goal { *q_goal } else { *q };
        }
        let q_ref = self.q_ref;
        let q_err = q_ref - q;
        let mut theta = self.theta;
        let mut adapting = [false; L];
        let mut saturated = false;
        for l in 0..L {
            let e = q_err[l];
            if libm::fabs(e) < s.deadband {
                continue;
            }
            adapting[l] = true;
            for j in 0..J {
                let num = theta[(j, l)] + s.dt * s.gamma[(j, l)] * phi[(j, l)] * e;
                let mut t = num / (1.0 + s.dt * s.sigma[(j, l)] * libm::fabs(e));
                if let Some(b) = &s.bounds {
                    let c = t.clamp(b.min[(j, l)], b.max[(j, l)]);
                    saturated |= c != t;
                    t = c;
                }
                theta[(j, l)] = t;
            }
        }
        let omega =
            SVector::<f64, L>::from_fn(|l, _| (0..J).map(|j| theta[(j, l)] * phi[(j, l)]).sum());
        if !theta.iter().all(|v| v.is_finite()) || !omega.iter().all(|v| v.is_finite()) {
            return self.held();
        }
        self.theta = theta;
        self.started = true;
        let rate = if s.follow_goal {
            SVector::zeros()
        } else {
            s.alpha.component_mul(&(q_goal - q_ref))
        };
        if !s.follow_goal {
            for l in 0..L {
                self.q_ref[l] = q_goal[l] + (q_ref[l] - q_goal[l]) * self.decay[l];
            }
        }
        self.last = MracOutput {
            omega,
            q_ref,
            q_ref_rate: rate,
            q_err,
            adapting,
            status: if saturated {
                StepStatus::Saturated
            } else {
                StepStatus::Ok
            },
        };
        self.last
    }

    fn held(&self) -> MracOutput<L> {
        MracOutput {
            status: StepStatus::HeldNonFinite,
            adapting: [false; L],
            ..self.last
        }
    }

    /// Saves θ to a JSON file (see [`save_theta`]).
    #[cfg(all(feature = "std", feature = "serde"))]
    pub fn save_theta(&self, path: impl AsRef<std::path::Path>) -> Result<(), ThetaFileError> {
        save_theta(path, &self.theta)
    }

    /// Loads θ from a JSON file written by [`save_theta`] into this engine.
    #[cfg(all(feature = "std", feature = "serde"))]
    pub fn load_theta(&mut self, path: impl AsRef<std::path::Path>) -> Result<(), ThetaFileError> {
        self.theta = load_theta(path)?;
        Ok(())
    }
}

#[cfg(all(feature = "std", feature = "serde"))]
pub use file::{load_theta, save_theta, ThetaFileError};

#[cfg(all(feature = "std", feature = "serde"))]
mod file {
    use nalgebra::SMatrix;
    use std::fmt;
    use std::path::Path;
    use std::vec::Vec;

    /// θ on disk: `{"parameters": J, "joints": L, "theta": [[θ₁…θ_J] per joint]}`.
    #[derive(serde::Serialize, serde::Deserialize)]
    struct ThetaJson {
        parameters: usize,
        joints: usize,
        theta: Vec<Vec<f64>>,
    }

    /// Why a θ file could not be written or read.
    #[non_exhaustive]
    #[derive(Debug)]
    pub enum ThetaFileError {
        /// The file could not be opened, written or read.
        Io(std::io::Error),
        /// The file is not valid θ JSON.
        Json(serde_json::Error),
        /// The file holds θ of another shape.
        Shape {
            /// `(parameters, joints)` expected.
            expected: (usize, usize),
            /// `(parameters, joints)` found.
            found: (usize, usize),
        },
        /// The file holds a NaN or infinite θ.
        NonFinite,
    }

    impl fmt::Display for ThetaFileError {
        fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            match self {
                ThetaFileError::Io(e) => write!(f, "θ file: {e}"),
                ThetaFileError::Json(e) => write!(f, "θ file is not valid θ JSON: {e}"),
                ThetaFileError::Shape { expected, found } => write!(
                    f,
                    "θ file holds {}×{} parameters, expected {}×{}",
                    found.0, found.1, expected.0, expected.1
                ),
                ThetaFileError::NonFinite => f.write_str("θ file holds a NaN or infinite value"),
            }
        }
    }

    impl std::error::Error for ThetaFileError {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            match self {
                ThetaFileError::Io(e) => Some(e),
                ThetaFileError::Json(e) => Some(e),
                _ => None,
            }
        }
    }

    /// Writes θ (one column per joint) as JSON.
    pub fn save_theta<const J: usize, const L: usize>(
        path: impl AsRef<Path>,
        theta: &SMatrix<f64, J, L>,
    ) -> Result<(), ThetaFileError> {
        let doc = ThetaJson {
            parameters: J,
            joints: L,
            theta: (0..L)
                .map(|l| theta.column(l).iter().copied().collect())
                .collect(),
        };
        let text = serde_json::to_string_pretty(&doc).map_err(ThetaFileError::Json)?;
        std::fs::write(path, text).map_err(ThetaFileError::Io)
    }

    /// Reads θ written by [`save_theta`], checking its shape and values.
    pub fn load_theta<const J: usize, const L: usize>(
        path: impl AsRef<Path>,
    ) -> Result<SMatrix<f64, J, L>, ThetaFileError> {
        let text = std::fs::read_to_string(path).map_err(ThetaFileError::Io)?;
        let doc: ThetaJson = serde_json::from_str(&text).map_err(ThetaFileError::Json)?;
        let shape_ok = doc.parameters == J
            && doc.joints == L
            && doc.theta.len() == L
            && doc.theta.iter().all(|c| c.len() == J);
        if !shape_ok {
            return Err(ThetaFileError::Shape {
                expected: (J, L),
                found: (doc.parameters, doc.joints),
            });
        }
        let theta = SMatrix::<f64, J, L>::from_fn(|j, l| doc.theta[l][j]);
        if !theta.iter().all(|v| v.is_finite()) {
            return Err(ThetaFileError::NonFinite);
        }
        Ok(theta)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{SMatrix, Vector1, Vector2};

    /// Textbook case: true plant `ẋ = a_p x + b u + w`, controller's model
    /// `ẋ = a_n x + b u − Ω` (Eq 7), inverse-dynamics control on the model:
    /// `u = (q̇_ref + k (q_ref − x) − a_n x + Ω)/b`. With Φ = [x, 1] the ideal θ is
    /// `−[a_p − a_n, w]`. Returns (θ, mean |e| over the last goal period, max |θ|).
    fn textbook(path: OmegaPath, adapt: bool) -> (SMatrix<f64, 2, 1>, f64, f64) {
        let (a_p, a_n, b, w) = (-0.5, -2.0, 2.0, 0.8);
        let k = 5.0;
        let dt = 1e-3;
        let settings = MracSettings::<2, 1> {
            dt,
            alpha: Vector1::new(2.0),
            // Γ = 0: the nominal loop (θ stays 0).
            gamma: SMatrix::<f64, 2, 1>::repeat(if adapt { 20.0 } else { 0.0 }),
            sigma: SMatrix::zeros(),
            deadband: 0.0,
            path,
            ..MracSettings::default()
        };
        let mut mrac = Mrac::new(settings).unwrap();
        let mut x = 0.0;
        let mut tail = 0.0;
        let mut max_theta: f64 = 0.0;
        let period = 8.0;
        let steps = (10.0 * period / dt) as usize;
        let tail_start = steps - (period / dt) as usize;
        for i in 0..steps {
            let t = i as f64 * dt;
            let goal = if ((t / (period / 2.0)) as usize).is_multiple_of(2) {
                1.0
            } else {
                -0.5
            };
            let phi = SMatrix::<f64, 2, 1>::new(x, 1.0);
            let out = mrac.step(&Vector1::new(goal), &Vector1::new(x), &phi);
            let omega = out.omega[0];
            let base = (out.q_ref_rate[0] + k * (out.q_ref[0] - x) - a_n * x) / b;
            let u = match path {
                OmegaPath::PredictionModel => base + omega / b, // model drift −Ω cancelled
                OmegaPath::Input => {
                    mrac.path()
                        .adjust_input(&Vector1::new(base), omega, &Vector1::new(-1.0 / b))[0]
                }
                OmegaPath::Off => base,
            };
            // Exact ZOH step of the true plant.
            let e = (a_p * dt).exp();
            x = e * x + (e - 1.0) / a_p * (b * u + w);
            if i >= tail_start {
                tail += out.q_err[0].abs();
            }
            max_theta = max_theta.max(mrac.theta().abs().max());
        }
        (*mrac.theta(), tail / (steps - tail_start) as f64, max_theta)
    }

    #[test]
    fn tracking_error_converges_with_bounded_theta_on_a_mismatched_first_order_plant() {
        let (theta, err, max_theta) = textbook(OmegaPath::PredictionModel, true);
        let (_, err_nominal, _) = textbook(OmegaPath::PredictionModel, false);
        assert!(
            err_nominal > 0.05,
            "mismatch must hurt the nominal loop: {err_nominal}"
        );
        assert!(
            err < 0.01 * err_nominal,
            "adaptive {err} vs nominal {err_nominal}"
        );
        assert!(max_theta < 5.0, "θ bounded: {max_theta}");
        // Square-wave goals excite both regressor entries: θ near −[a_p − a_n, w].
        assert!(
            (theta[0] + 1.5).abs() < 0.1 && (theta[1] + 0.8).abs() < 0.1,
            "{theta}"
        );
    }

    #[test]
    fn input_path_with_the_matching_direction_equals_the_model_path() {
        let a = textbook(OmegaPath::PredictionModel, true);
        let b = textbook(OmegaPath::Input, true);
        assert!((a.0 - b.0).abs().max() < 1e-9 && (a.1 - b.1).abs() < 1e-9);
        assert_eq!(OmegaPath::PredictionModel.drift_offset(0.3), -0.3);
        assert_eq!(OmegaPath::Input.drift_offset(0.3), 0.0);
        let u = Vector2::new(1.0, 2.0);
        assert_eq!(
            OmegaPath::PredictionModel.adjust_input(&u, 0.5, &Vector2::new(-1.0, 1.0)),
            u
        );
        assert_eq!(
            OmegaPath::Input.adjust_input(&u, 0.5, &Vector2::new(-1.0, 1.0)),
            Vector2::new(1.5, 1.5)
        );
    }

    fn engine(sigma: f64, deadband: f64) -> Mrac<2, 1> {
        Mrac::new(MracSettings {
            dt: 0.01,
            gamma: SMatrix::<f64, 2, 1>::new(2.0, 0.5),
            sigma: SMatrix::repeat(sigma),
            deadband,
            follow_goal: true,
            ..MracSettings::default()
        })
        .unwrap()
    }

    #[test]
    fn deadband_freezes_theta_symmetrically() {
        let mut m = engine(0.1, PAPER_DEADBAND);
        let phi = SMatrix::<f64, 2, 1>::new(1.0, -2.0);
        m.step(&Vector1::new(0.1), &Vector1::new(0.0), &phi);
        let theta = *m.theta();
        assert!(theta != SMatrix::<f64, 2, 1>::zeros());
        for e in [0.99, -0.99, 0.5, -0.0, 0.0] {
            let out = m.step(&Vector1::new(e * PAPER_DEADBAND), &Vector1::new(0.0), &phi);
            assert!(!out.adapting[0]);
            assert_eq!(*m.theta(), theta, "error {e}°: θ must not move");
        }
        let out = m.step(&Vector1::new(-PAPER_DEADBAND), &Vector1::new(0.0), &phi);
        assert!(
            out.adapting[0] && *m.theta() != theta,
            "|q_err| = 1° adapts"
        );
    }

    #[test]
    fn sigma_bounds_theta_under_a_persistent_error_where_sigma_zero_drifts() {
        // A persistent error the loop cannot remove (e.g. a saturated actuator under a
        // load): q_err = 0.1 rad for 200 s.
        let e = 0.1;
        let phi = SMatrix::<f64, 2, 1>::new(1.0, -2.0);
        let steps = 20_000;
        let run = |sigma: f64| {
            let mut m = engine(sigma, PAPER_DEADBAND);
            let mut peak: f64 = 0.0;
            for _ in 0..steps {
                m.step(&Vector1::new(e), &Vector1::new(0.0), &phi);
                peak = peak.max(m.theta().abs().max());
            }
            (*m.theta(), peak)
        };
        let (drift, _) = run(0.0);
        // σ = 0: forward Euler of a constant rate is exact, θ = Γ Φ e t.
        let t = steps as f64 * 0.01;
        assert!(
            (drift[0] - 2.0 * 1.0 * e * t).abs() < 1e-9
                && (drift[1] + 0.5 * 2.0 * e * t).abs() < 1e-9
        );
        let (leaky, peak) = run(2.0);
        // σ > 0: θ → Γ Φ sgn(e)/σ = [1, −0.5] and never beyond it.
        assert!(
            (leaky[0] - 1.0).abs() < 1e-9 && (leaky[1] + 0.5).abs() < 1e-9,
            "{leaky}"
        );
        assert!(peak <= 1.0 + 1e-12);
        assert!(drift.abs().max() > 10.0 * peak);
    }

    #[test]
    fn projection_keeps_theta_in_its_box() {
        let mut m = Mrac::new(MracSettings::<2, 1> {
            sigma: SMatrix::zeros(),
            follow_goal: true,
            bounds: Some(ThetaBounds {
                min: SMatrix::repeat(-0.5),
                max: SMatrix::repeat(0.25),
            }),
            ..MracSettings::default()
        })
        .unwrap();
        let phi = SMatrix::<f64, 2, 1>::new(1.0, -1.0);
        let mut status = StepStatus::Ok;
        for _ in 0..10_000 {
            status = m.step(&Vector1::new(1.0), &Vector1::new(0.0), &phi).status;
        }
        assert_eq!(status, StepStatus::Saturated);
        assert_eq!(*m.theta(), SMatrix::<f64, 2, 1>::new(0.25, -0.5));
    }

    #[test]
    fn reference_model_is_exact_first_order() {
        let mut m = Mrac::<1, 1>::new(MracSettings {
            dt: 0.01,
            alpha: Vector1::new(3.0),
            ..MracSettings::default()
        })
        .unwrap();
        let phi = SMatrix::<f64, 1, 1>::new(0.0);
        m.step(&Vector1::new(1.0), &Vector1::new(0.0), &phi); // q_ref starts at q = 0
        let mut q_ref = 0.0;
        for k in 1..=100 {
            q_ref = m.step(&Vector1::new(1.0), &Vector1::new(0.0), &phi).q_ref[0];
            let exact = 1.0 - (-3.0 * k as f64 * 0.01).exp();
            assert!((q_ref - exact).abs() < 1e-12);
        }
        assert!(q_ref > 0.9);
    }

    #[test]
    fn non_finite_inputs_never_produce_nan() {
        let mut m = engine(0.1, 0.0);
        let phi = SMatrix::<f64, 2, 1>::new(1.0, 0.5);
        let good = m.step(&Vector1::new(0.3), &Vector1::new(0.0), &phi);
        let theta = *m.theta();
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for out in [
                m.step(&Vector1::new(0.3), &Vector1::new(bad), &phi),
                m.step(&Vector1::new(bad), &Vector1::new(0.0), &phi),
                m.step(
                    &Vector1::new(0.3),
                    &Vector1::new(0.0),
                    &SMatrix::<f64, 2, 1>::new(bad, 1.0),
                ),
            ] {
                assert_eq!(out.status, StepStatus::HeldNonFinite);
                assert_eq!(out.omega, good.omega);
                assert_eq!(*m.theta(), theta);
            }
        }
        // Finite but overflowing products are held too.
        let out = m.step(
            &Vector1::new(1e300),
            &Vector1::new(-1e300),
            &SMatrix::<f64, 2, 1>::new(1e300, 1.0),
        );
        assert!(out.omega.iter().all(|v| v.is_finite()) && m.theta().iter().all(|v| v.is_finite()));
        assert!(
            Mrac::<2, 1>::with_theta(MracSettings::default(), SMatrix::repeat(f64::NAN)).is_err()
        );
    }

    #[test]
    fn settings_are_validated() {
        assert!(MracSettings::<6, 1>::default().validate().is_ok());
        let bad = MracSettings::<6, 1> {
            deadband: -1.0,
            ..MracSettings::default()
        };
        assert!(Mrac::new(bad).is_err());
        let bad = MracSettings::<2, 1> {
            gamma: SMatrix::repeat(f64::NAN),
            ..MracSettings::default()
        };
        assert!(bad.validate().is_err());
    }

    #[cfg(all(feature = "std", feature = "serde"))]
    #[test]
    fn theta_round_trips_through_a_file() {
        let dir = std::env::temp_dir().join(format!("softctl-adapt-theta-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("theta_m0.json");
        let theta =
            SMatrix::<f64, 10, 3>::from_fn(|j, l| (j as f64 + 0.1) * (l as f64 - 1.3) / 7.0);
        let mut m = Mrac::<10, 3>::with_theta(MracSettings::default(), theta).unwrap();
        m.save_theta(&path).unwrap();
        let mut fresh = Mrac::<10, 3>::new(MracSettings::default()).unwrap();
        fresh.load_theta(&path).unwrap();
        assert_eq!(*fresh.theta(), theta); // bit-exact: serde_json round-trips f64
        assert!(matches!(
            load_theta::<6, 1>(&path),
            Err(ThetaFileError::Shape { .. })
        ));
        std::fs::write(&path, "{").unwrap();
        assert!(matches!(
            load_theta::<10, 3>(&path),
            Err(ThetaFileError::Json(_))
        ));
        assert!(matches!(
            load_theta::<10, 3>(dir.join("missing.json")),
            Err(ThetaFileError::Io(_))
        ));
        let _ = m.step(
            &nalgebra::SVector::zeros(),
            &nalgebra::SVector::zeros(),
            &SMatrix::zeros(),
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
