//! Solver and controller settings: plain structs with `Default` and `validate()`.

use crate::error::MpcError;

/// Settings of the embedded dual active-set solver ([`crate::ActiveSet`]).
///
/// Tolerances act on the solver's internal least-distance problem, whose constraint
/// rows are normalised to unit length and whose objective is scaled so that the
/// Hessian's largest diagonal entry is 1: `primal_tol` is then a distance in the
/// decision variables' (scaled) units. Scale inputs so that one unit is meaningful
/// (see [`crate::Scaling`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ActiveSetSettings {
    /// Cap on working-set changes per solve.
    pub max_iter: u32,
    /// Largest constraint violation accepted at the solution.
    pub primal_tol: f64,
    /// Largest wrong-signed multiplier accepted at the solution.
    pub dual_tol: f64,
    /// A new working-set row whose pivot falls below this is treated as linearly
    /// dependent on the others (the singular step of the method).
    pub singular_tol: f64,
    /// Start each solve from the previous solve's working set.
    pub warm_start: bool,
    /// An optimal point's active simple bounds are set exactly, and it gets one step
    /// of iterative refinement unless every active general row already meets its KKT
    /// conditions to this tolerance, in the measure of
    /// [`crate::DenseQp::kkt_residuals`] (primal and complementarity residuals,
    /// relative to `1 + |bound|`). 0 refines every optimal point with an active
    /// constraint.
    #[cfg_attr(feature = "serde", serde(default = "default_refine_tol"))]
    pub refine_tol: f64,
}

impl Default for ActiveSetSettings {
    fn default() -> Self {
        ActiveSetSettings {
            max_iter: 500,
            primal_tol: 1e-10,
            dual_tol: 1e-12,
            singular_tol: 1e-11,
            warm_start: true,
            refine_tol: default_refine_tol(),
        }
    }
}

/// `ActiveSetSettings::default().refine_tol`: a hundredth of the 1e-8 the solver's
/// KKT residuals are held to. On the Grub's closed-loop QPs the unrefined points'
/// active rows hold to 3e-12 (distance) and their stationarity to 4e-14 (relative),
/// and 11 of 400 are refined. A stiff penalty shows as larger residuals and is
/// refined; what an ill-conditioned `H` costs, a step in the same precision does not
/// restore (see the solver's test of it).
const fn default_refine_tol() -> f64 {
    1e-10
}

impl ActiveSetSettings {
    /// The default settings with an iteration budget of `max_iter`.
    pub fn with_max_iter(max_iter: u32) -> Self {
        ActiveSetSettings {
            max_iter,
            ..ActiveSetSettings::default()
        }
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), MpcError> {
        if self.max_iter == 0 {
            return Err(MpcError::InvalidSetting("max_iter must be at least 1"));
        }
        for (v, name) in [
            (self.primal_tol, "primal_tol must be finite and > 0"),
            (self.dual_tol, "dual_tol must be finite and > 0"),
            (self.singular_tol, "singular_tol must be finite and > 0"),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(MpcError::InvalidSetting(name));
            }
        }
        if !(self.refine_tol.is_finite() && self.refine_tol >= 0.0) {
            return Err(MpcError::InvalidSetting(
                "refine_tol must be finite and ≥ 0",
            ));
        }
        Ok(())
    }
}

/// Controller settings that are not weights, limits or scales.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MpcSettings {
    /// Prediction horizon in use, `1 ≤ horizon ≤ N` where `N` is the controller
    /// type's horizon capacity; `None` means `N`. One instantiation can then serve
    /// every horizon up to its capacity (the Python bindings do so).
    #[cfg_attr(feature = "serde", serde(default))]
    pub horizon: Option<usize>,
    /// Control horizon `N_u` (1 ≤ `N_u` ≤ N): moves are free for the first `N_u`
    /// steps and held at `u_{N_u−1}` after. `None` means `N_u = N`.
    pub control_horizon: Option<usize>,
    /// Embedded solver settings (ignored by the Clarabel backend).
    pub solver: ActiveSetSettings,
}

impl MpcSettings {
    /// Checks the solver settings and that `1 ≤ N_u ≤ horizon ≤ capacity`.
    pub fn validate(&self, capacity: usize) -> Result<(), MpcError> {
        self.solver.validate()?;
        let horizon = self.horizon_for(capacity);
        if horizon == 0 || horizon > capacity {
            return Err(MpcError::InvalidSetting(
                "horizon must be between 1 and the horizon capacity N",
            ));
        }
        match self.control_horizon {
            Some(nc) if nc == 0 || nc > horizon => Err(MpcError::InvalidSetting(
                "control_horizon must be between 1 and the prediction horizon",
            )),
            _ => Ok(()),
        }
    }

    /// The prediction horizon for a controller of horizon capacity `capacity`.
    pub fn horizon_for(&self, capacity: usize) -> usize {
        self.horizon.unwrap_or(capacity)
    }

    /// `N_u` for a controller of horizon capacity `capacity`.
    pub fn control_horizon_for(&self, capacity: usize) -> usize {
        self.control_horizon
            .unwrap_or_else(|| self.horizon_for(capacity))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_bad_values_are_named() {
        assert!(MpcSettings::default().validate(10).is_ok());
        for nc in [0, 11] {
            let s = MpcSettings {
                control_horizon: Some(nc),
                ..MpcSettings::default()
            };
            assert!(s.validate(10).is_err());
        }
        let a = ActiveSetSettings {
            primal_tol: f64::NAN,
            ..ActiveSetSettings::default()
        };
        assert_eq!(
            a.validate(),
            Err(MpcError::InvalidSetting(
                "primal_tol must be finite and > 0"
            ))
        );
        let a = ActiveSetSettings {
            max_iter: 0,
            ..ActiveSetSettings::default()
        };
        assert!(a.validate().is_err());
    }
}
