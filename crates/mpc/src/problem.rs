//! What an MPC problem is made of: the prediction model, the weights, the limits and
//! the units the solver works in.
//!
//! Everything here is in the plant's physical units (SI: pascals, radians, seconds,
//! or whatever the model uses); [`Scaling`] only changes the numbers the solver sees.

use crate::error::MpcError;
use nalgebra::{SMatrix, SVector};
use softctl_plant::DiscreteAffine;

/// The discrete prediction model `x_{k+1} = A x_k + B u_k + d_k`, `y_k = C x_k`.
///
/// The drift `d_k` is not part of the model: it is passed to every step (it changes
/// every step in Coupling-Torque MPC), see [`crate::Preview`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct LinearModel<const NX: usize, const NU: usize, const NY: usize> {
    /// State transition matrix.
    pub a: SMatrix<f64, NX, NX>,
    /// Input matrix.
    pub b: SMatrix<f64, NX, NU>,
    /// Output matrix.
    pub c: SMatrix<f64, NY, NX>,
}

impl<const NX: usize, const NU: usize, const NY: usize> LinearModel<NX, NU, NY> {
    /// The model of a zero-order-hold discretisation (`softctl_plant::zoh`) with output
    /// matrix `c`; pass `discrete.d` as the step's disturbance.
    pub fn from_discrete(discrete: &DiscreteAffine<NX, NU>, c: SMatrix<f64, NY, NX>) -> Self {
        LinearModel {
            a: discrete.a,
            b: discrete.b,
            c,
        }
    }

    pub(crate) fn check(&self) -> Result<(), MpcError> {
        let finite = self.a.iter().all(|v| v.is_finite())
            && self.b.iter().all(|v| v.is_finite())
            && self.c.iter().all(|v| v.is_finite());
        if finite {
            Ok(())
        } else {
            Err(MpcError::NonFiniteData("model"))
        }
    }
}

/// Cost weights of `Σ_{k=1..N} (y_k − s_k)ᵀ Q_k (y_k − s_k) + Σ_{k=0..N−1} u_kᵀ R u_k
/// + Δu_kᵀ R_Δ Δu_k`, with `Q_k = Q` for `k < N` and `Q_N` the terminal weight.
///
/// `Δu_0 = u_0 − u_{−1}` with `u_{−1}` the input applied in the previous step; moves
/// after the control horizon are zero. `Q` and the terminal weight may be positive
/// semidefinite; the condensed Hessian must be positive definite, which holds whenever
/// `R` or `R_Δ` is.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Weights<const NU: usize, const NY: usize> {
    /// Output tracking weight `Q`.
    pub q: SMatrix<f64, NY, NY>,
    /// Terminal output weight `Q_N` (`None`: `Q`).
    pub q_terminal: Option<SMatrix<f64, NY, NY>>,
    /// Input weight `R`.
    pub r: SMatrix<f64, NU, NU>,
    /// Input-rate weight `R_Δ`.
    pub r_delta: SMatrix<f64, NU, NU>,
}

impl<const NU: usize, const NY: usize> Weights<NU, NY> {
    /// Diagonal weights `Q = diag(q)`, `R = diag(r)`, `R_Δ = diag(r_delta)`, no
    /// separate terminal weight.
    pub fn diagonal(q: SVector<f64, NY>, r: SVector<f64, NU>, r_delta: SVector<f64, NU>) -> Self {
        Weights {
            q: SMatrix::from_diagonal(&q),
            q_terminal: None,
            r: SMatrix::from_diagonal(&r),
            r_delta: SMatrix::from_diagonal(&r_delta),
        }
    }

    pub(crate) fn check(&self) -> Result<(), MpcError> {
        let qt = self.q_terminal.unwrap_or(self.q);
        let finite = self.q.iter().chain(qt.iter()).all(|v| v.is_finite())
            && self
                .r
                .iter()
                .chain(self.r_delta.iter())
                .all(|v| v.is_finite());
        if !finite {
            return Err(MpcError::NonFiniteData("weights"));
        }
        let sym = |m: &[f64], n: usize| {
            (0..n).all(|i| {
                (0..n).all(|j| {
                    let (a, b) = (m[i * n + j], m[j * n + i]);
                    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
                })
            })
        };
        if !sym(self.q.as_slice(), NY)
            || !sym(qt.as_slice(), NY)
            || !sym(self.r.as_slice(), NU)
            || !sym(self.r_delta.as_slice(), NU)
        {
            return Err(MpcError::InvalidSetting("weights must be symmetric"));
        }
        Ok(())
    }
}

/// Input box, input rate limits and soft output bounds. `±∞` disables a bound.
///
/// The rate limit applies to every free move, including the first:
/// `|u_0 − u_{−1}| ≤ δ`. If `u_{−1}` lies so far outside the box that no input meets
/// both, the box wins and the first move's rate limit is dropped for that step.
///
/// Output bounds are soft, with one slack per bounded output shared over the horizon
/// (`y_min − ε ≤ y_k ≤ y_max + ε`, `ε ≥ 0`) and cost `ρ ε + ρ₂ ε²` added to the
/// objective. The linear term makes it an exact penalty: if a solution without
/// violation exists and `ρ` exceeds the total multiplier of the hard-constrained
/// problem's output bounds, the solution is that of the hard constraints (`ε = 0`);
/// `ρ₂ > 0` keeps the Hessian positive definite.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Limits<const NU: usize, const NY: usize> {
    /// Lower input bound.
    pub u_min: SVector<f64, NU>,
    /// Upper input bound.
    pub u_max: SVector<f64, NU>,
    /// Largest input change per step `δ` (> 0; `∞` for none).
    pub du_max: SVector<f64, NU>,
    /// Soft lower output bound.
    pub y_min: SVector<f64, NY>,
    /// Soft upper output bound.
    pub y_max: SVector<f64, NY>,
    /// Linear soft-bound penalty `ρ` per output unit of violation.
    pub soft_linear: f64,
    /// Quadratic soft-bound penalty `ρ₂` per squared output unit.
    pub soft_quadratic: f64,
}

impl<const NU: usize, const NY: usize> Default for Limits<NU, NY> {
    fn default() -> Self {
        Limits {
            u_min: SVector::repeat(f64::NEG_INFINITY),
            u_max: SVector::repeat(f64::INFINITY),
            du_max: SVector::repeat(f64::INFINITY),
            y_min: SVector::repeat(f64::NEG_INFINITY),
            y_max: SVector::repeat(f64::INFINITY),
            soft_linear: 1e4,
            soft_quadratic: 1.0,
        }
    }
}

impl<const NU: usize, const NY: usize> Limits<NU, NY> {
    /// Checks bound order and ranges.
    pub fn validate(&self) -> Result<(), MpcError> {
        for i in 0..NU {
            let (lo, hi, d) = (self.u_min[i], self.u_max[i], self.du_max[i]);
            if lo.is_nan()
                || hi.is_nan()
                || lo > hi
                || lo == f64::INFINITY
                || hi == f64::NEG_INFINITY
            {
                return Err(MpcError::InvalidSetting("input bounds need u_min ≤ u_max"));
            }
            if d.is_nan() || d <= 0.0 {
                return Err(MpcError::InvalidSetting("rate limits must be > 0"));
            }
        }
        for j in 0..NY {
            let (lo, hi) = (self.y_min[j], self.y_max[j]);
            if lo.is_nan()
                || hi.is_nan()
                || lo > hi
                || lo == f64::INFINITY
                || hi == f64::NEG_INFINITY
            {
                return Err(MpcError::InvalidSetting("output bounds need y_min ≤ y_max"));
            }
        }
        let soft = (0..NY).any(|j| self.y_min[j].is_finite() || self.y_max[j].is_finite());
        if soft
            && !(self.soft_linear.is_finite()
                && self.soft_linear >= 0.0
                && self.soft_quadratic.is_finite()
                && self.soft_quadratic > 0.0)
        {
            return Err(MpcError::InvalidSetting(
                "soft penalties need ρ ≥ 0 and ρ₂ > 0, both finite",
            ));
        }
        Ok(())
    }

    /// The input box only.
    pub fn input_box(u_min: SVector<f64, NU>, u_max: SVector<f64, NU>) -> Self {
        Limits {
            u_min,
            u_max,
            ..Self::default()
        }
    }
}

/// Units the solver works in: `u = input ⊙ ũ` and `y = output ⊙ ỹ`.
///
/// The plant is SI, so a pneumatic input is in pascals (0 … 137 895 Pa = 20 psig);
/// a solver working in pascals sees Hessian entries of order 1e-10 next to ones of
/// order 1 and its tolerances (absolute, in the solver's units) mean nothing. With
/// `input = 1000` the solver works in kPa; with `input = p_max` in fractions of the
/// full range. Weights, limits, setpoints and the returned input stay physical: the
/// optimum does not depend on the scaling, only the conditioning does (tested).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Scaling<const NU: usize, const NY: usize> {
    /// Physical size of one solver unit, per input (> 0).
    pub input: SVector<f64, NU>,
    /// Physical size of one solver unit, per output (> 0).
    pub output: SVector<f64, NY>,
}

impl<const NU: usize, const NY: usize> Default for Scaling<NU, NY> {
    fn default() -> Self {
        Scaling {
            input: SVector::repeat(1.0),
            output: SVector::repeat(1.0),
        }
    }
}

impl<const NU: usize, const NY: usize> Scaling<NU, NY> {
    /// Every input in units of `input`, outputs unscaled.
    pub fn inputs(input: f64) -> Self {
        Scaling {
            input: SVector::repeat(input),
            output: SVector::repeat(1.0),
        }
    }

    /// Checks that every scale is finite and positive.
    pub fn validate(&self) -> Result<(), MpcError> {
        if self
            .input
            .iter()
            .chain(self.output.iter())
            .all(|s| s.is_finite() && *s > 0.0)
        {
            Ok(())
        } else {
            Err(MpcError::InvalidSetting("scales must be finite and > 0"))
        }
    }
}
