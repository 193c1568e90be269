//! Paper B's phenomenological muscle model (Eq 5–8, Table 2).
//!
//! One pneumatic artificial muscle as a mass–spring–damper in scaled units:
//!
//! ```text
//! ẍ + P₁ x + P₂ ẋ = P₃ U          state [x, ẋ], output y = x      (Eq 8)
//! ```
//!
//! `x` is the muscle's length scaled to `[0, 10]` (see [`crate::carr::LengthScale`])
//! and `U` the regulator command in volts, `[0, 10]`. Time is in seconds. The paper
//! identifies `(P₁, P₂, P₃)` by particle swarm optimisation; Table 2 gives its values
//! for one model of all four muscles and for the upper and lower pairs separately.

use crate::dynamics::{Measured, Plant};
use crate::linearize::ContinuousAffine;
use nalgebra::{SMatrix, SVector, Vector1, Vector2};

/// Eq 8's parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PamLinear {
    /// Stiffness term P₁, 1/s².
    pub p1: f64,
    /// Damping term P₂, 1/s.
    pub p2: f64,
    /// Input gain P₃, (scaled length unit)/(V·s²).
    pub p3: f64,
}

impl PamLinear {
    /// Table 2, single-model setup: one parameter set for all four muscles.
    pub const SINGLE: PamLinear = PamLinear {
        p1: 0.547499,
        p2: 0.124483,
        p3: 0.445087,
    };
    /// Table 2, dual-model setup: the upper pair (PAMs 1 and 2).
    pub const UPPER: PamLinear = PamLinear {
        p1: 0.778931,
        p2: 0.032553,
        p3: 0.387574,
    };
    /// Table 2, dual-model setup: the lower pair (PAMs 3 and 4).
    pub const LOWER: PamLinear = PamLinear {
        p1: 0.134703,
        p2: 0.595939,
        p3: 0.335659,
    };

    /// The model from a parameter vector `[P₁, P₂, P₃]` (as a particle swarm holds it).
    pub fn from_array(p: [f64; 3]) -> Self {
        PamLinear {
            p1: p[0],
            p2: p[1],
            p3: p[2],
        }
    }

    /// `[P₁, P₂, P₃]`.
    pub fn to_array(&self) -> [f64; 3] {
        [self.p1, self.p2, self.p3]
    }

    /// The exact state-space form: `ẋ = [[0, 1], [−P₁, −P₂]] x + [0, P₃] U`.
    pub fn state_space(&self) -> ContinuousAffine<2, 1> {
        ContinuousAffine {
            a: SMatrix::<f64, 2, 2>::new(0.0, 1.0, -self.p1, -self.p2),
            b: SMatrix::<f64, 2, 1>::new(0.0, self.p3),
            d: Vector2::zeros(),
        }
    }

    /// Steady-state output per volt, `P₃ / P₁`.
    pub fn dc_gain(&self) -> f64 {
        self.p3 / self.p1
    }
}

impl Plant<2, 1> for PamLinear {
    fn derivative(&self, _t: f64, x: &SVector<f64, 2>, u: &SVector<f64, 1>) -> SVector<f64, 2> {
        Vector2::new(x[1], self.p3 * u[0] - self.p1 * x[0] - self.p2 * x[1])
    }
}

impl Measured<2, 1> for PamLinear {
    fn measure(&self, x: &SVector<f64, 2>) -> SVector<f64, 1> {
        Vector1::new(x[0])
    }
}

/// The output matrix `C = [1, 0]`.
pub fn output_matrix() -> SMatrix<f64, 1, 2> {
    SMatrix::<f64, 1, 2>::new(1.0, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{simulate_hold, zoh};

    #[test]
    fn step_response_matches_the_second_order_closed_form() {
        // Underdamped: x(t) = K (1 − e^{−ζωt}(cos ω_d t + ζω/ω_d sin ω_d t)).
        let m = PamLinear::SINGLE;
        let w = m.p1.sqrt();
        let zeta = m.p2 / (2.0 * w);
        let wd = w * (1.0 - zeta * zeta).sqrt();
        let u = 3.0;
        let k = m.dc_gain() * u;
        let t = 4.0;
        let exact =
            k * (1.0 - (-zeta * w * t).exp() * ((wd * t).cos() + zeta * w / wd * (wd * t).sin()));
        let x = simulate_hold(&m, 0.0, &Vector2::zeros(), &Vector1::new(u), t, 4000);
        assert!((x[0] - exact).abs() < 1e-10, "{} vs {}", x[0], exact);
        let d = zoh(&m.state_space(), t);
        let xd = d.step(&Vector2::zeros(), &Vector1::new(u));
        assert!((xd[0] - exact).abs() < 1e-12);
    }
}
