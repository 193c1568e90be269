//! Classical fixed-step fourth-order Runge–Kutta integration.

use crate::dynamics::Plant;
use nalgebra::SVector;

/// One RK4 step of length `h` from `(t, x)` with the input `u` held constant.
pub fn rk4_step<P, const NX: usize, const NU: usize>(
    plant: &P,
    t: f64,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    h: f64,
) -> SVector<f64, NX>
where
    P: Plant<NX, NU> + ?Sized,
{
    let k1 = plant.derivative(t, x, u);
    let k2 = plant.derivative(t + 0.5 * h, &(x + k1 * (0.5 * h)), u);
    let k3 = plant.derivative(t + 0.5 * h, &(x + k2 * (0.5 * h)), u);
    let k4 = plant.derivative(t + h, &(x + k3 * h), u);
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

/// Integrates over `duration` with `u` held (a zero-order hold, as a controller running
/// at a slower rate than the plant applies its input), using `steps` equal RK4 steps.
/// Returns the state at `t + duration`.
pub fn simulate_hold<P, const NX: usize, const NU: usize>(
    plant: &P,
    t: f64,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    duration: f64,
    steps: usize,
) -> SVector<f64, NX>
where
    P: Plant<NX, NU> + ?Sized,
{
    let steps = steps.max(1);
    let h = duration / steps as f64;
    let mut x = *x;
    for k in 0..steps {
        x = rk4_step(plant, t + k as f64 * h, &x, u, h);
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Harmonic oscillator ẍ = −x.
    struct Oscillator;
    impl Plant<2, 1> for Oscillator {
        fn derivative(
            &self,
            _t: f64,
            x: &SVector<f64, 2>,
            _u: &SVector<f64, 1>,
        ) -> SVector<f64, 2> {
            SVector::from([x[1], -x[0]])
        }
    }

    #[test]
    fn rk4_is_fourth_order_on_the_oscillator() {
        let x0 = SVector::from([1.0, 0.0]);
        let u = SVector::from([0.0]);
        let err = |steps: usize| {
            let x = simulate_hold(&Oscillator, 0.0, &x0, &u, 1.0, steps);
            ((x[0] - 1f64.cos()).powi(2) + (x[1] + 1f64.sin()).powi(2)).sqrt()
        };
        let (e1, e2) = (err(10), err(20));
        let order = (e1 / e2).log2();
        assert!((order - 4.0).abs() < 0.1, "observed order {order}");
        assert!(err(1000) < 1e-13);
    }
}
