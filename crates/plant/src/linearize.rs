//! Linearisation of a plant about an operating point.

use crate::dynamics::Plant;
use nalgebra::{SMatrix, SVector};

/// An affine continuous-time model `ẋ = A x + B u + d`.
///
/// Produced by [`linearize`] (a first-order Taylor model about a point) and by the
/// paper-A models' state-dependent form (Eq 1: `A(x) x + B u + M⁻¹G`), and turned into
/// a discrete model by [`crate::zoh`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContinuousAffine<const NX: usize, const NU: usize> {
    /// State matrix.
    pub a: SMatrix<f64, NX, NX>,
    /// Input matrix.
    pub b: SMatrix<f64, NX, NU>,
    /// Constant drift (gravity, the operating point's offset, a disturbance).
    pub d: SVector<f64, NX>,
}

impl<const NX: usize, const NU: usize> ContinuousAffine<NX, NU> {
    /// `A x + B u + d`.
    pub fn eval(&self, x: &SVector<f64, NX>, u: &SVector<f64, NU>) -> SVector<f64, NX> {
        self.a * x + self.b * u + self.d
    }
}

/// First-order Taylor model of `plant` about `(x0, u0)` at time `t`, by central
/// differences with a step of `1e-6·max(1, |x_j|)` per coordinate (truncation error
/// O(ε²) on smooth models, about 1e-9 relative here).
///
/// The returned model satisfies `eval(x0, u0) = f(t, x0, u0)` exactly, so an MPC that
/// predicts with it is exact at the operating point.
pub fn linearize<P, const NX: usize, const NU: usize>(
    plant: &P,
    t: f64,
    x0: &SVector<f64, NX>,
    u0: &SVector<f64, NU>,
) -> ContinuousAffine<NX, NU>
where
    P: Plant<NX, NU> + ?Sized,
{
    let f0 = plant.derivative(t, x0, u0);
    let mut a = SMatrix::<f64, NX, NX>::zeros();
    for j in 0..NX {
        let eps = 1e-6 * x0[j].abs().max(1.0);
        let (mut xp, mut xm) = (*x0, *x0);
        xp[j] += eps;
        xm[j] -= eps;
        let col = (plant.derivative(t, &xp, u0) - plant.derivative(t, &xm, u0)) / (2.0 * eps);
        a.set_column(j, &col);
    }
    let mut b = SMatrix::<f64, NX, NU>::zeros();
    for j in 0..NU {
        let eps = 1e-6 * u0[j].abs().max(1.0);
        let (mut up, mut um) = (*u0, *u0);
        up[j] += eps;
        um[j] -= eps;
        let col = (plant.derivative(t, x0, &up) - plant.derivative(t, x0, &um)) / (2.0 * eps);
        b.set_column(j, &col);
    }
    let d = f0 - a * x0 - b * u0;
    ContinuousAffine { a, b, d }
}
