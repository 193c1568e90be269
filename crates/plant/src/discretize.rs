//! Exact zero-order-hold discretisation of an affine model.
//!
//! For `ẋ = A x + B u + d` with `u` and `d` held over a sample `h`,
//!
//! ```text
//! x_{k+1} = A_d x_k + B_d u_k + d_d,
//! A_d = e^{A h},   F = ∫₀ʰ e^{A s} ds,   B_d = F B,   d_d = F d.
//! ```
//!
//! `e^{Ah}` and `F` are computed together by scaling and squaring: both are evaluated
//! by their Taylor series at `τ = h / 2^s`, with `s` chosen so that `‖A τ‖₁ ≤ 1/2`
//! (summed until a term falls below 1e-18, at most 24 terms), then doubled `s` times with
//! `E(2τ) = E(τ)²` and `F(2τ) = (I + E(τ)) F(τ)`. Unlike the augmented-matrix form
//! `exp([[A, B, d], [0, 0, 0]] h)` this needs no `NX + NU + 1` sized matrix, which
//! stable const generics cannot express, and it works for singular `A` (integrators).

use crate::linearize::ContinuousAffine;
use nalgebra::{SMatrix, SVector};

/// An affine discrete-time model `x_{k+1} = A x_k + B u_k + d`, the form the MPC
/// predicts with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiscreteAffine<const NX: usize, const NU: usize> {
    /// State transition matrix `A_d`.
    pub a: SMatrix<f64, NX, NX>,
    /// Input matrix `B_d`.
    pub b: SMatrix<f64, NX, NU>,
    /// Constant drift `d_d` accumulated over one sample.
    pub d: SVector<f64, NX>,
    /// Sample time in seconds.
    pub dt: f64,
}

impl<const NX: usize, const NU: usize> DiscreteAffine<NX, NU> {
    /// `A x + B u + d`.
    pub fn step(&self, x: &SVector<f64, NX>, u: &SVector<f64, NU>) -> SVector<f64, NX> {
        self.a * x + self.b * u + self.d
    }
}

/// Number of Taylor terms evaluated at the scaled step.
const TAYLOR_TERMS: usize = 24;

/// `(e^{A h}, ∫₀ʰ e^{A s} ds)` by scaling and squaring (see the module docs).
pub fn expm_and_integral<const N: usize>(
    a: &SMatrix<f64, N, N>,
    h: f64,
) -> (SMatrix<f64, N, N>, SMatrix<f64, N, N>) {
    let norm = (0..N)
        .map(|j| a.column(j).iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
        * h.abs();
    let mut squarings = 0u32;
    let mut scale = 1.0;
    while norm * scale > 0.5 && squarings < 1000 {
        squarings += 1;
        scale *= 0.5;
    }
    let tau = h * scale;
    let at = a * tau;
    // E = Σ (Aτ)^k / k!,  F = τ Σ (Aτ)^k / (k+1)!
    let mut term = SMatrix::<f64, N, N>::identity(); // (Aτ)^k / k!
    let mut e = term;
    let mut f = term;
    for k in 1..TAYLOR_TERMS {
        term = term * at / k as f64;
        e += term;
        f += term / (k + 1) as f64;
        // ‖Aτ‖ ≤ ½ makes the remaining terms a geometric tail below the current one:
        // once it is under the rounding of E's entries (≥ 1 − ½ on the diagonal) the
        // sum is complete in double precision.
        if term.iter().all(|v| v.abs() < 1e-18) {
            break;
        }
    }
    f *= tau;
    for _ in 0..squarings {
        f += e * f;
        e = e * e;
    }
    (e, f)
}

/// Exact zero-order-hold discretisation of `model` with sample time `dt`.
pub fn zoh<const NX: usize, const NU: usize>(
    model: &ContinuousAffine<NX, NU>,
    dt: f64,
) -> DiscreteAffine<NX, NU> {
    let (e, f) = expm_and_integral(&model.a, dt);
    DiscreteAffine {
        a: e,
        b: f * model.b,
        d: f * model.d,
        dt,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};

    #[test]
    fn scalar_system_matches_closed_form() {
        for &(a, b, d, h) in &[
            (-2.0, 3.0, 0.5, 0.01),
            (-0.3, 1.0, -1.0, 2.0),
            (1.7, 0.2, 0.1, 0.5),
            (-40.0, 2.0, 0.0, 0.3),
        ] {
            let m = ContinuousAffine::<1, 1> {
                a: Matrix1::new(a),
                b: Matrix1::new(b),
                d: Vector1::new(d),
            };
            let z = zoh(&m, h);
            let e: f64 = (a * h).exp();
            let phi = (e - 1.0) / a;
            assert!((z.a[0] - e).abs() <= 1e-12 * e.max(1.0), "A_d for a={a}");
            assert!(
                (z.b[0] - phi * b).abs() <= 1e-12 * phi.abs().max(1.0),
                "B_d for a={a}"
            );
            assert!(
                (z.d[0] - phi * d).abs() <= 1e-12 * phi.abs().max(1.0),
                "d_d for a={a}"
            );
        }
    }

    #[test]
    fn double_integrator_matches_closed_form() {
        for &h in &[1e-3, 0.05, 1.0, 7.5] {
            let m = ContinuousAffine::<2, 1> {
                a: Matrix2::new(0.0, 1.0, 0.0, 0.0),
                b: Matrix2x1(0.0, 1.0),
                d: Vector2::new(0.0, -9.81),
            };
            let z = zoh(&m, h);
            let a_exact = Matrix2::new(1.0, h, 0.0, 1.0);
            assert!((z.a - a_exact).abs().max() <= 1e-12);
            assert!((z.b[0] - h * h / 2.0).abs() <= 1e-12 * h * h);
            assert!((z.b[1] - h).abs() <= 1e-12 * h);
            assert!((z.d[0] + 9.81 * h * h / 2.0).abs() <= 1e-12 * 9.81 * h * h);
        }
    }

    #[test]
    fn oscillator_rotation_is_exact_over_many_periods() {
        // ẋ = [[0, ω], [−ω, 0]] x: e^{Ah} is a rotation by ωh, even for ωh ≫ 1.
        let w = 3.0;
        let h = 10.0;
        let m = ContinuousAffine::<2, 1> {
            a: Matrix2::new(0.0, w, -w, 0.0),
            b: Matrix2x1(0.0, 0.0),
            d: Vector2::zeros(),
        };
        let z = zoh(&m, h);
        let (s, c) = (w * h).sin_cos();
        assert!((z.a - Matrix2::new(c, s, -s, c)).abs().max() <= 1e-12);
    }

    #[allow(non_snake_case)]
    fn Matrix2x1(a: f64, b: f64) -> nalgebra::Matrix2x1<f64> {
        nalgebra::Matrix2x1::new(a, b)
    }
}
