//! Setup errors and the status of one solve.

use core::fmt;

/// Why a problem could not be set up (sizes, settings, an indefinite Hessian).
///
/// Setup errors are returned by the constructors and `set_*` methods; a control step
/// never fails with one of these, it reports a [`SolveStatus`] instead.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum MpcError {
    /// The condensed Hessian is not positive definite (Cholesky met a pivot ≤ 0):
    /// give `R` or `R_Δ` positive definite, or a positive soft-constraint weight.
    NotPositiveDefinite,
    /// The decision-vector capacity `NZ` is smaller than the problem needs.
    DecisionCapacity {
        /// Variables the problem needs (`NU·N_u` + number of slacks).
        needed: usize,
        /// The const parameter `NZ`.
        capacity: usize,
    },
    /// The general-constraint capacity `NM` is smaller than the problem needs.
    ConstraintCapacity {
        /// Rows the problem needs (rate limits plus soft output bounds).
        needed: usize,
        /// The const parameter `NM`.
        capacity: usize,
    },
    /// A setting is out of range; the text names it.
    InvalidSetting(&'static str),
    /// A matrix or vector passed at setup holds NaN or an infinity where that is not
    /// allowed; the text names it.
    NonFiniteData(&'static str),
    /// The Clarabel backend refused the problem or an update.
    Backend(&'static str),
}

impl fmt::Display for MpcError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MpcError::NotPositiveDefinite => {
                f.write_str("the condensed Hessian is not positive definite")
            }
            MpcError::DecisionCapacity { needed, capacity } => write!(
                f,
                "the problem needs {needed} decision variables but NZ = {capacity}"
            ),
            MpcError::ConstraintCapacity { needed, capacity } => write!(
                f,
                "the problem needs {needed} general constraint rows but NM = {capacity}"
            ),
            MpcError::InvalidSetting(what) => write!(f, "invalid setting: {what}"),
            MpcError::NonFiniteData(what) => write!(f, "non-finite data in {what}"),
            MpcError::Backend(what) => write!(f, "QP backend: {what}"),
        }
    }
}

impl core::error::Error for MpcError {}

/// How one solve (or one control step) ended.
///
/// Every status comes with an input that respects the input box and rate limits;
/// only [`SolveStatus::Optimal`] means that input is the QP's exact minimiser.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum SolveStatus {
    /// The KKT conditions hold to the solver tolerances.
    #[default]
    Optimal,
    /// The iteration cap was hit; the returned input is the last iterate clipped to
    /// the input box ∩ rate window.
    IterationLimit,
    /// The solver proved the constraints inconsistent (cannot happen for the MPC
    /// problems built here unless the data are degenerate); the returned input is
    /// clipped as for [`SolveStatus::IterationLimit`].
    Infeasible,
    /// The state, setpoint, disturbance or previous input held NaN or an infinity;
    /// nothing was solved and the previous input is held (clipped to the box; the
    /// last safe one when the previous input itself is not finite).
    NonFiniteInput,
    /// The backend failed (Clarabel only: numerical trouble or a refused update).
    BackendFailure,
}

impl SolveStatus {
    /// `true` for [`SolveStatus::Optimal`].
    pub fn is_optimal(self) -> bool {
        self == SolveStatus::Optimal
    }
}

impl fmt::Display for SolveStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SolveStatus::Optimal => "optimal",
            SolveStatus::IterationLimit => "iteration limit reached; input clipped to the limits",
            SolveStatus::Infeasible => "constraints infeasible; input clipped to the limits",
            SolveStatus::NonFiniteInput => {
                "non-finite state, setpoint, disturbance or input; previous input held"
            }
            SolveStatus::BackendFailure => "QP backend failed; input clipped to the limits",
        })
    }
}

/// Status and effort of one QP solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct SolveInfo {
    /// How the solve ended.
    pub status: SolveStatus,
    /// Active-set changes (embedded solver) or interior-point iterations (Clarabel).
    pub iterations: u32,
}
