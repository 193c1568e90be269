//! State estimates a controller builds from its sensors.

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
}
