//! `tanh` for the smoothed Coulomb friction of the simulated joints, at about half the
//! cost of `libm::tanh` and within 2 ulp of it.
//!
//! Friction is evaluated once per joint in every derivative of the truth plant, four
//! times per RK4 step, and `libm::tanh` (`expm1` and a division on one dependency
//! chain) was the single dearest function of a King Louie sweep. This is Cody and
//! Waite's algorithm (*Software Manual for the Elementary Functions*, Prentice Hall
//! 1980, ch. 13), whose form Cephes and many C libraries also use: below `ln 3 / 2`
//! the rational form `f + f·g·P(g)/Q(g)`, `g = f²`, with their coefficients for 53-bit
//! precision, above it `1 − 2/(e^{2f} + 1)`, and `±1` where `tanh` rounds to it. The
//! test holds it within 2 ulp of `libm::tanh` over ±25.

/// Where the rational form gives way to the exponential one, `ln 3 / 2`.
#[allow(clippy::excessive_precision)]
const RATIONAL_BELOW: f64 = 0.549_306_144_334_054_8;

/// Above this `|x|`, `tanh x` is `±1` in double precision (`1 − tanh 19.1 < 2⁻⁵⁴`).
const SATURATED_ABOVE: f64 = 19.1;

/// The numerator `P(g) = p₀ + p₁ g + p₂ g²` (Cody & Waite, ch. 13, 53-bit set; the
/// digits as published, which round to the doubles used).
#[allow(clippy::excessive_precision)]
const P: [f64; 3] = [
    -0.161_341_190_239_962_280_53e4,
    -0.992_259_296_722_360_833_13e2,
    -0.964_374_927_772_254_697_87,
];

/// The denominator `Q(g) = q₀ + q₁ g + q₂ g² + g³` (as `P`).
#[allow(clippy::excessive_precision)]
const Q: [f64; 3] = [
    0.484_023_570_719_886_886_86e4,
    0.223_377_207_189_623_129_26e4,
    0.112_744_743_805_349_493_35e3,
];

/// The hyperbolic tangent of `x` (odd; NaN for NaN).
#[inline]
pub fn tanh(x: f64) -> f64 {
    let f = x.abs();
    let r = if f < RATIONAL_BELOW {
        let g = f * f;
        let p = (P[2] * g + P[1]) * g + P[0];
        let q = ((g + Q[2]) * g + Q[1]) * g + Q[0];
        f + f * (g * p / q)
    } else if f <= SATURATED_ABOVE {
        let h = 0.5 - 1.0 / (libm::exp(f + f) + 1.0);
        h + h
    } else if f.is_nan() {
        return x;
    } else {
        1.0
    };
    r.copysign(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance from `b` in units of `b`'s last place.
    fn ulps(a: f64, b: f64) -> f64 {
        let ulp = f64::from_bits(b.abs().to_bits() + 1) - b.abs();
        (a - b).abs() / ulp
    }

    #[test]
    fn within_two_ulp_of_libm_and_exactly_odd() {
        let mut worst: f64 = 0.0;
        for i in 0..=400_000 {
            let x = -25.0 + 50.0 * f64::from(i) / 400_000.0;
            let (a, b) = (tanh(x), libm::tanh(x));
            worst = worst.max(ulps(a, b));
            assert_eq!(tanh(-x).to_bits(), (-a).to_bits(), "{x}");
        }
        assert!(worst <= 2.0, "{worst} ulp");
        // Tiny arguments: tanh x = x to double precision.
        for x in [1e-300, 1e-20, 1e-9, 3e-5] {
            assert!(ulps(tanh(x), libm::tanh(x)) <= 1.0, "{x}");
        }
        // Either side of the switch, the saturation and the special values.
        for x in [RATIONAL_BELOW, SATURATED_ABOVE, 19.2, 700.0, 1e308] {
            assert!(ulps(tanh(x), libm::tanh(x)) <= 2.0, "{x}");
        }
        assert_eq!(tanh(f64::INFINITY), 1.0);
        assert_eq!(tanh(f64::NEG_INFINITY), -1.0);
        assert!(tanh(f64::NAN).is_nan());
        assert_eq!(tanh(0.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(tanh(-0.0).to_bits(), (-0.0f64).to_bits());
    }
}
