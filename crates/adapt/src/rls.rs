//! Recursive least squares with forgetting (paper A Section III's inertia estimate, or
//! any model linear in its parameters, `y = φᵀθ + noise`).
//!
//! ```text
//! e  = y − φᵀθ                      prior error
//! k  = P φ / (λ + φᵀ P φ)           gain
//! θ ← θ + k e
//! P ← [(I − k φᵀ) P (I − k φᵀ)ᵀ + λ k kᵀ] / λ      (Joseph form)
//! P ← (P + Pᵀ)/2
//! ```
//!
//! The Joseph form equals the textbook `(P − k φᵀ P)/λ` in exact arithmetic but keeps
//! `P` positive semi-definite under rounding; the explicit symmetrisation removes the
//! rounding asymmetry. With `λ < 1` and poor excitation `P` grows like `λ^{−k}`
//! ("covariance wind-up"); a trace bound ([`CovarianceGuard`]) either scales `P` back
//! to the bound or resets it to `p₀ I`. [`Rls::reset_covariance`] resets on demand (e.g.
//! when a payload is known to have changed). A step whose data are NaN or infinite, or
//! whose denominator is not positive, changes nothing.

use crate::error::{require, AdaptError, StepStatus};
use nalgebra::{SMatrix, SVector};

/// What to do when `trace P` exceeds [`RlsSettings::trace_max`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum CovarianceGuard {
    /// Scale `P` so its trace equals the bound (keeps its shape).
    Clamp,
    /// Reset `P` to `p₀ I`.
    Reset,
}

/// RLS settings.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RlsSettings {
    /// Forgetting factor λ in (0, 1]. Default 0.99 (assumed: paper A gives none; a memory
    /// of ≈1/(1 − λ) = 100 samples, ⅓ s at 300 Hz, matching its "settles within 0.4 s").
    pub forgetting: f64,
    /// Initial (and reset) covariance `p₀`, `P = p₀ I`. Default 1e3 (assumed: little
    /// trust in the initial estimate).
    pub initial_covariance: f64,
    /// Bound on `trace P`. Default `1e6` (assumed: three decades above `p₀`).
    pub trace_max: f64,
    /// Action at the bound. Default [`CovarianceGuard::Clamp`] (assumed).
    pub guard: CovarianceGuard,
}

impl Default for RlsSettings {
    fn default() -> Self {
        RlsSettings {
            forgetting: 0.99,
            initial_covariance: 1e3,
            trace_max: 1e6,
            guard: CovarianceGuard::Clamp,
        }
    }
}

impl RlsSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), AdaptError> {
        require(
            self.forgetting > 0.0 && self.forgetting <= 1.0,
            "forgetting",
            "in (0, 1]",
        )?;
        require(
            self.initial_covariance > 0.0 && self.initial_covariance.is_finite(),
            "initial_covariance",
            "finite and > 0",
        )?;
        require(
            self.trace_max.is_finite() && self.trace_max > 0.0,
            "trace_max",
            "finite and > 0",
        )
    }
}

/// One RLS update's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RlsOutput {
    /// Prior prediction error `y − φᵀθ` (0 when held).
    pub error: f64,
    /// `HeldNonFinite` when nothing was updated; `Saturated` when the trace guard acted.
    pub status: StepStatus,
}

/// Recursive least squares over `P` parameters; `P + P²` floats of state, no heap.
#[derive(Clone, Debug, PartialEq)]
pub struct Rls<const P: usize> {
    settings: RlsSettings,
    theta: SVector<f64, P>,
    cov: SMatrix<f64, P, P>,
}

impl<const P: usize> Rls<P> {
    /// An estimator starting at `theta0` with `P = p₀ I`.
    pub fn new(settings: RlsSettings, theta0: SVector<f64, P>) -> Result<Self, AdaptError> {
        settings.validate()?;
        require(
            settings.trace_max >= P as f64 * settings.initial_covariance,
            "trace_max",
            "≥ P · initial_covariance (the trace of the initial covariance)",
        )?;
        if !theta0.iter().all(|v| v.is_finite()) {
            return Err(AdaptError::NonFinite);
        }
        Ok(Rls {
            settings,
            theta: theta0,
            cov: SMatrix::identity() * settings.initial_covariance,
        })
    }

    /// The settings in force.
    pub fn settings(&self) -> &RlsSettings {
        &self.settings
    }

    /// The current estimate θ.
    pub fn estimate(&self) -> &SVector<f64, P> {
        &self.theta
    }

    /// The covariance `P`.
    pub fn covariance(&self) -> &SMatrix<f64, P, P> {
        &self.cov
    }

    /// `P ← p₀ I`, keeping θ.
    pub fn reset_covariance(&mut self) {
        self.cov = SMatrix::identity() * self.settings.initial_covariance;
    }

    /// One measurement `y ≈ φᵀθ`. Does not allocate.
    pub fn update(&mut self, phi: &SVector<f64, P>, y: f64) -> RlsOutput {
        let held = RlsOutput {
            error: 0.0,
            status: StepStatus::HeldNonFinite,
        };
        if !y.is_finite() || !phi.iter().all(|v| v.is_finite()) {
            return held;
        }
        let lambda = self.settings.forgetting;
        let p_phi = self.cov * phi;
        let denom = lambda + phi.dot(&p_phi);
        if denom.is_nan() || denom <= 0.0 || denom.is_infinite() {
            return held;
        }
        let k = p_phi / denom;
        let e = y - phi.dot(&self.theta);
        let theta = self.theta + k * e;
        let ikh = SMatrix::<f64, P, P>::identity() - k * phi.transpose();
        let mut cov = (ikh * self.cov * ikh.transpose() + k * k.transpose() * lambda) / lambda;
        cov = (cov + cov.transpose()) * 0.5;
        if !theta.iter().all(|v| v.is_finite()) || !cov.iter().all(|v| v.is_finite()) {
            return held;
        }
        self.theta = theta;
        let mut status = StepStatus::Ok;
        let trace = cov.trace();
        if trace > self.settings.trace_max || (0..P).any(|i| cov[(i, i)] <= 0.0) {
            status = StepStatus::Saturated;
            match self.settings.guard {
                CovarianceGuard::Clamp if trace > 0.0 && (0..P).all(|i| cov[(i, i)] > 0.0) => {
                    cov *= self.settings.trace_max / trace;
                }
                _ => cov = SMatrix::identity() * self.settings.initial_covariance,
            }
        }
        self.cov = cov;
        RlsOutput { error: e, status }
    }
}

/// Paper A Section III: the Grub's rotational inertia `I` by RLS on
///
/// ```text
/// q̈ = (1/I) τ_known,   τ_known = K_γ⁺ p⁺ − K_γ⁻ p⁻ − K_d q̇ − K_p q + G(q) + τ_stop
/// ```
///
/// with the known torque as the regressor and the measured acceleration as the output,
/// estimating `1/I`. That way round, the noise of a twice-differenced encoder sits in
/// the output, where least squares stays unbiased; as the regressor (`I q̈ = τ_known`)
/// it would bias the estimate toward zero (errors in variables).
///
/// Assumed known: every term of `τ_known`, taken from the given
/// [`softctl_plant::grub::Grub`] model (torque constants, stiffness, damping, the gravity
/// torque `G(q)` of the model's masses, the end stop), and the measured state
/// `[q̇, q, p⁺, p⁻]` plus an angular acceleration `q̈` supplied by the caller (e.g. a
/// central second difference of the encoder). Only `I` is estimated: if the model's
/// payload mass is wrong, so is its `G(q)`, and the estimate absorbs the difference.
/// Samples whose `|τ_known|` is at most [`GrubInertiaEstimator::excitation_torque`]
/// carry no information worth the noise and are skipped.
#[derive(Clone, Debug, PartialEq)]
pub struct GrubInertiaEstimator {
    /// Estimates `1/I`.
    rls: Rls<1>,
    /// Smallest `|τ_known|`, N·m, that updates the estimate (0: every sample).
    pub excitation_torque: f64,
}

impl GrubInertiaEstimator {
    /// Starts at `initial_inertia` (kg·m², > 0), updating on every sample.
    pub fn new(settings: RlsSettings, initial_inertia: f64) -> Result<Self, AdaptError> {
        require(
            initial_inertia.is_finite() && initial_inertia > 0.0,
            "initial_inertia",
            "finite and > 0",
        )?;
        Ok(GrubInertiaEstimator {
            rls: Rls::new(settings, SVector::from([1.0 / initial_inertia]))?,
            excitation_torque: 0.0,
        })
    }

    /// The torque the model knows at state `x`, N·m (the regressor).
    pub fn known_torque(model: &softctl_plant::grub::Grub, x: &SVector<f64, 4>) -> f64 {
        let j = &model.params.joint;
        let (qd, q, pp, pm) = (x[0], x[1], x[2], x[3]);
        j.chamber_torque(pp, pm)
            + j.passive_torque(q, qd)
            + model.gravity_torque(q)
            + model.stop_torque(q, qd)
    }

    /// One sample: state `x = [q̇, q, p⁺, p⁻]` and acceleration `qdd`. A sample below
    /// the excitation threshold changes nothing and reports [`StepStatus::Ok`].
    pub fn update(
        &mut self,
        model: &softctl_plant::grub::Grub,
        x: &SVector<f64, 4>,
        qdd: f64,
    ) -> RlsOutput {
        if !x.iter().all(|v| v.is_finite()) || !qdd.is_finite() {
            return RlsOutput {
                error: 0.0,
                status: StepStatus::HeldNonFinite,
            };
        }
        self.update_torque(Self::known_torque(model, x), qdd)
    }

    /// One sample of the regression `q̈ = (1/I) τ` with the regressor `tau` (N·m)
    /// given directly, e.g. a known torque averaged to match how `qdd` was formed from
    /// samples. The same excitation gate applies.
    pub fn update_torque(&mut self, tau: f64, qdd: f64) -> RlsOutput {
        if !tau.is_finite() || !qdd.is_finite() {
            return RlsOutput {
                error: 0.0,
                status: StepStatus::HeldNonFinite,
            };
        }
        if tau.abs() <= self.excitation_torque {
            return RlsOutput {
                error: 0.0,
                status: StepStatus::Ok,
            };
        }
        self.rls.update(&SVector::from([tau]), qdd)
    }

    /// The inertia estimate `1 / (1/I)^`, kg·m².
    pub fn inertia(&self) -> f64 {
        1.0 / self.rls.estimate()[0]
    }

    /// The underlying estimator of `1/I`.
    pub fn rls(&self) -> &Rls<1> {
        &self.rls
    }

    /// Resets the covariance, e.g. when a payload is attached.
    pub fn reset_covariance(&mut self) {
        self.rls.reset_covariance();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector4};
    use softctl_plant::grub::Grub;
    use softctl_plant::noise::Rng;
    use softctl_plant::Plant;

    const TRUE: [f64; 4] = [1.5, -2.0, 0.3, 4.0];

    fn run(settings: RlsSettings, noise: f64, n: usize, seed: u64) -> Rls<4> {
        let mut rng = Rng::new(seed);
        let truth = SVector::<f64, 4>::from(TRUE);
        let mut rls = Rls::new(settings, SVector::zeros()).unwrap();
        for _ in 0..n {
            let phi = SVector::<f64, 4>::from_fn(|_, _| rng.normal());
            let y = phi.dot(&truth) + noise * rng.normal();
            rls.update(&phi, y);
        }
        rls
    }

    #[test]
    fn recovers_a_noise_free_linear_regression_to_1e_9() {
        for lambda in [1.0, 0.99] {
            let s = RlsSettings {
                forgetting: lambda,
                initial_covariance: 1e8,
                trace_max: 1e9,
                ..RlsSettings::default()
            };
            let rls = run(s, 0.0, 500, 7);
            let err = (rls.estimate() - SVector::<f64, 4>::from(TRUE)).abs().max();
            assert!(err < 1e-9, "λ = {lambda}: error {err}");
        }
    }

    #[test]
    fn converges_with_noise() {
        let s = RlsSettings {
            forgetting: 1.0,
            ..RlsSettings::default()
        };
        for seed in 1..4 {
            let rls = run(s, 0.1, 5000, seed);
            let err = (rls.estimate() - SVector::<f64, 4>::from(TRUE)).abs().max();
            // Standard error ≈ 0.1/√5000 ≈ 0.0014 per parameter.
            assert!(err < 0.01, "seed {seed}: error {err}");
            let p = rls.covariance();
            assert_eq!(*p, p.transpose());
            assert!(
                p.trace() < 4.0 / 4000.0 * 1.5,
                "P ≈ (ΦᵀΦ)⁻¹: trace {}",
                p.trace()
            );
        }
    }

    #[test]
    fn forgetting_tracks_a_parameter_change() {
        let mut rng = Rng::new(3);
        let mut rls = Rls::<2>::new(
            RlsSettings {
                forgetting: 0.95,
                ..RlsSettings::default()
            },
            SVector::zeros(),
        )
        .unwrap();
        for k in 0..600 {
            let truth = if k < 300 {
                Vector2::new(1.0, 2.0)
            } else {
                Vector2::new(-1.0, 0.5)
            };
            let phi = Vector2::new(rng.normal(), rng.normal());
            rls.update(&phi, phi.dot(&truth));
        }
        assert!((rls.estimate() - Vector2::new(-1.0, 0.5)).abs().max() < 1e-6);
    }

    #[test]
    fn covariance_stays_symmetric_and_bounded_without_excitation() {
        for guard in [CovarianceGuard::Clamp, CovarianceGuard::Reset] {
            let s = RlsSettings {
                forgetting: 0.9,
                trace_max: 1e5,
                guard,
                ..RlsSettings::default()
            };
            let mut rls = Rls::<3>::new(s, SVector::zeros()).unwrap();
            let mut guarded = false;
            for k in 0..2000 {
                // Excitation in one direction only, then none at all.
                let phi = if k < 50 {
                    SVector::<f64, 3>::new(1.0, 1.0, 0.0)
                } else {
                    SVector::zeros()
                };
                guarded |= rls.update(&phi, 1.0).status == StepStatus::Saturated;
                let p = rls.covariance();
                assert_eq!(*p, p.transpose());
                assert!(
                    p.trace() <= 1e5 * (1.0 + 1e-12),
                    "{guard:?}: trace {}",
                    p.trace()
                );
                assert!((0..3).all(|i| p[(i, i)] > 0.0));
            }
            assert!(guarded);
        }
        let mut rls = Rls::<2>::new(RlsSettings::default(), SVector::zeros()).unwrap();
        rls.update(&Vector2::new(1.0, 0.0), 1.0);
        rls.reset_covariance();
        assert_eq!(*rls.covariance(), SMatrix::<f64, 2, 2>::identity() * 1e3);
    }

    #[test]
    fn non_finite_data_change_nothing() {
        let mut rls = run(RlsSettings::default(), 0.0, 50, 1);
        let (theta, cov) = (*rls.estimate(), *rls.covariance());
        for bad in [f64::NAN, f64::INFINITY] {
            let phi = SVector::<f64, 4>::new(1.0, bad, 0.0, 0.0);
            assert_eq!(rls.update(&phi, 1.0).status, StepStatus::HeldNonFinite);
            assert_eq!(
                rls.update(&SVector::repeat(1.0), bad).status,
                StepStatus::HeldNonFinite
            );
        }
        assert_eq!((*rls.estimate(), *rls.covariance()), (theta, cov));
        let huge = SVector::<f64, 4>::repeat(1e300);
        rls.update(&huge, 1e300);
        assert!(rls.estimate().iter().all(|v| v.is_finite()));
        assert!(rls.covariance().iter().all(|v| v.is_finite()));
        assert!(RlsSettings {
            forgetting: 0.0,
            ..RlsSettings::default()
        }
        .validate()
        .is_err());
    }

    #[test]
    fn grub_inertia_is_estimated_from_the_truth_model() {
        // Open-loop pressure steps on the loaded Grub; q̈ from the model itself, so the
        // estimate must reach the model's inertia (≈0.1 kg·m², paper A).
        let g = Grub::default();
        let truth = g.inertia();
        let mut est = GrubInertiaEstimator::new(RlsSettings::default(), 0.01).unwrap();
        let dt = 1.0 / 300.0;
        let mut x = Vector4::new(0.0, 0.0, 0.0, 0.0);
        for k in 0..300 {
            let t = k as f64 * dt;
            let u = if ((t * 2.0) as usize).is_multiple_of(2) {
                Vector2::new(60_000.0, 20_000.0)
            } else {
                Vector2::new(20_000.0, 60_000.0)
            };
            let qdd = g.derivative(t, &x, &u)[0];
            est.update(&g, &x, qdd);
            x = softctl_plant::rk4_step(&g, t, &x, &u, dt);
        }
        let rel = (est.inertia() - truth).abs() / truth;
        assert!(rel < 1e-6, "estimate {} vs {truth}", est.inertia());
        assert!((0.05..0.2).contains(&truth));
    }
}
