//! The plant trait every simulated robot implements.

use nalgebra::SVector;

/// A continuous-time model `ẋ = f(t, x, u)` with `NX` states and `NU` inputs.
///
/// The scenario runner, the Python layer and the linearisation all drive a plant only
/// through this trait. Inputs outside the physical range are saturated inside
/// [`Plant::derivative`] the way the hardware saturates them (a pressure regulator
/// cannot exceed its supply), so a controller can never drive the model outside it.
///
/// ```
/// use nalgebra::SVector;
/// use softctl_plant::{rk4_step, Plant};
///
/// /// ẋ = −x + u.
/// struct Lag;
/// impl Plant<1, 1> for Lag {
///     fn derivative(&self, _t: f64, x: &SVector<f64, 1>, u: &SVector<f64, 1>) -> SVector<f64, 1> {
///         u - x
///     }
/// }
/// let x = rk4_step(&Lag, 0.0, &SVector::from([0.0]), &SVector::from([1.0]), 0.01);
/// assert!((x[0] - (1.0 - (-0.01f64).exp())).abs() < 1e-10);
/// ```
pub trait Plant<const NX: usize, const NU: usize> {
    /// Time derivative of the state.
    fn derivative(&self, t: f64, x: &SVector<f64, NX>, u: &SVector<f64, NU>) -> SVector<f64, NX>;

    /// The input the hardware actually applies for a commanded `u` (limits, clipping).
    /// The default applies `u` unchanged.
    fn saturate(&self, u: &SVector<f64, NU>) -> SVector<f64, NU> {
        *u
    }
}

/// A plant whose sensors report `NY` outputs `y = h(x)` (joint angles, footplate angles).
pub trait Measured<const NX: usize, const NY: usize> {
    /// Noise-free measurement of the state.
    fn measure(&self, x: &SVector<f64, NX>) -> SVector<f64, NY>;
}
