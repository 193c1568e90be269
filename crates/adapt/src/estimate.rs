//! State estimates a controller builds from its sensors: joint velocity from sampled
//! angles, and the constant input disturbance of a linear model (offset-free MPC).

use nalgebra::{Matrix3, SMatrix, Vector2, Vector3};

/// Joint velocity from sampled angles: the backward difference through a first-order
/// low-pass filter, `v_k = a v_{k−1} + (1 − a)(q_k − q_{k−1})/h`, `a = τ/(τ + h)`.
/// The first sample gives zero velocity; a non-finite sample is skipped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VelocityFilter {
    h: f64,
    a: f64,
    last: Option<f64>,
    v: f64,
}

impl VelocityFilter {
    /// A filter for sample time `h` and time constant `tau` (both s; `tau = 0` is the
    /// plain backward difference).
    pub fn new(h: f64, tau: f64) -> Self {
        VelocityFilter {
            h,
            a: tau / (tau + h),
            last: None,
            v: 0.0,
        }
    }

    /// The velocity estimate after sample `q`.
    pub fn update(&mut self, q: f64) -> f64 {
        if !q.is_finite() {
            return self.v;
        }
        if let Some(prev) = self.last {
            self.v = self.a * self.v + (1.0 - self.a) * (q - prev) / self.h;
        }
        self.last = Some(q);
        self.v
    }

    /// Forgets the samples seen.
    pub fn reset(&mut self) {
        self.last = None;
        self.v = 0.0;
    }
}

/// Offset-free state estimate of a second-order model with one input: the discrete
/// model `(A_d, b_d)` plus a constant input disturbance `w`, state `[x₁, x₂, w]`, by a
/// steady-state Kalman filter on the measured `x₁`.
///
/// Process noise per step on `[x₁, x₂, w]` is `diag(1e-6, 1e-4 h, 0.09 h)` and the
/// measurement noise `0.005²` (assumed for paper B's muscles: the disturbance may move
/// 0.3 V per √s, so a wrong model's mismatch is absorbed within a few tenths of a
/// second; the length's noise is the encoder's, ≈0.005 scaled units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InputDisturbanceObserver {
    a: Matrix3<f64>,
    b: Vector3<f64>,
    gain: Vector3<f64>,
    x: Vector3<f64>,
}

impl InputDisturbanceObserver {
    /// The filter for the discrete model `(a_d, b_d)` at sample time `dt`; its gain is
    /// the steady state of 2000 Riccati iterations.
    pub fn new(a_d: &SMatrix<f64, 2, 2>, b_d: &Vector2<f64>, dt: f64) -> Self {
        let mut a = Matrix3::zeros();
        a.fixed_view_mut::<2, 2>(0, 0).copy_from(a_d);
        a[(0, 2)] = b_d[0];
        a[(1, 2)] = b_d[1];
        a[(2, 2)] = 1.0;
        let b = Vector3::new(b_d[0], b_d[1], 0.0);
        let q = Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-4 * dt, 0.09 * dt));
        let r = 0.005f64 * 0.005;
        let c = Vector3::new(1.0, 0.0, 0.0);
        let mut p = Matrix3::identity();
        for _ in 0..2000 {
            let pc = p * c;
            let s = c.dot(&pc) + r;
            let p_post = p - pc * pc.transpose() / s;
            p = a * p_post * a.transpose() + q;
        }
        let pc = p * c;
        let gain = pc / (c.dot(&pc) + r);
        InputDisturbanceObserver {
            a,
            b,
            gain,
            x: Vector3::zeros(),
        }
    }

    /// Prediction with the input `u_prev` applied since the last sample, then the
    /// correction by measurement `y` (skipped when `y` is not finite). Returns
    /// `[x₁, x₂, w]`.
    pub fn update(&mut self, u_prev: f64, y: f64) -> Vector3<f64> {
        let pred = self.a * self.x + self.b * u_prev;
        if y.is_finite() && pred.iter().all(|v| v.is_finite()) {
            self.x = pred + self.gain * (y - pred[0]);
        } else if pred.iter().all(|v| v.is_finite()) {
            self.x = pred;
        }
        self.x
    }

    /// Back to the zero estimate.
    pub fn reset(&mut self) {
        self.x = Vector3::zeros();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ramp_gives_its_slope_and_nan_is_skipped() {
        let mut f = VelocityFilter::new(0.01, 0.02);
        let mut v = 0.0;
        for k in 0..200 {
            v = f.update(0.5 * k as f64 * 0.01);
        }
        assert!((v - 0.5).abs() < 1e-9);
        assert_eq!(f.update(f64::NAN), v);
        let mut plain = VelocityFilter::new(0.1, 0.0);
        plain.update(1.0);
        assert!((plain.update(1.3) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn the_observer_finds_a_constant_input_disturbance() {
        // x_{k+1} = 0.9 x_k + 0.1 (u + w), second state unused; true w = 0.7. The
        // observer is told of each input one sample later, as a controller is.
        let a = SMatrix::<f64, 2, 2>::new(0.9, 0.0, 0.0, 0.5);
        let b = Vector2::new(0.1, 0.0);
        let w = 0.7;
        let mut est = Vector3::zeros();
        let mut obs = InputDisturbanceObserver::new(&a, &b, 0.05);
        let mut x = 0.0;
        let mut u_prev = 0.0;
        for k in 0..2000 {
            est = obs.update(u_prev, x);
            let u = (k as f64 * 0.01).sin();
            x = 0.9 * x + 0.1 * (u + w);
            u_prev = u;
        }
        assert!((est[2] - w).abs() < 1e-6, "{est}");
        assert!(obs.update(u_prev, f64::NAN).iter().all(|v| v.is_finite()));
    }
}
