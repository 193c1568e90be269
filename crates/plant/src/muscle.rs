//! Force model of a FESTO DMSP-20-400N pneumatic artificial muscle.
//!
//! The published fit for this muscle (Sárosi's form; REFERENCE.md, "Hardware facts"):
//!
//! ```text
//! F(p, κ) = (a p + b) e^{c κ} + d p κ + e p + f,      F ≥ 0 (a muscle only pulls)
//! ```
//!
//! with `p` in bar and `κ` the contraction in percent of the nominal length. It gives
//! ≈1.8 kN at 6 bar and κ = 0 and falls to zero near 28 % contraction. The muscle can
//! only pull: [`DmspMuscle::force`] clamps at zero.

use crate::units::PA_PER_BAR;

/// The Sárosi-form fit of the DMSP-20-400N.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DmspMuscle {
    /// a, N/bar.
    pub a_n_per_bar: f64,
    /// b, N.
    pub b_n: f64,
    /// c, 1/%.
    pub c_per_percent: f64,
    /// d, N/(bar·%).
    pub d_n_per_bar_percent: f64,
    /// e, N/bar.
    pub e_n_per_bar: f64,
    /// f, N.
    pub f_n: f64,
    /// Nominal (uncontracted) length of the muscle's active part, m (400 mm: the
    /// "400" in DMSP-20-400N).
    pub nominal_length: f64,
}

impl Default for DmspMuscle {
    /// The published fit (REFERENCE.md).
    fn default() -> Self {
        DmspMuscle {
            a_n_per_bar: -4.35573,
            b_n: 281.22370,
            c_per_percent: -0.32866,
            d_n_per_bar_percent: -9.27035,
            e_n_per_bar: 302.20107,
            f_n: -263.69185,
            nominal_length: 0.400,
        }
    }
}

impl DmspMuscle {
    /// Pulling force, N, at gauge pressure `p` (Pa) and contraction `kappa` (fraction,
    /// 0.1 = 10 %). Zero where the fit goes negative.
    pub fn force(&self, p: f64, kappa: f64) -> f64 {
        let p_bar = p / PA_PER_BAR;
        let k = kappa * 100.0;
        let f = (self.a_n_per_bar * p_bar + self.b_n) * libm::exp(self.c_per_percent * k)
            + self.d_n_per_bar_percent * p_bar * k
            + self.e_n_per_bar * p_bar
            + self.f_n;
        f.max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn published_fit_landmarks() {
        let m = DmspMuscle::default();
        let f6 = m.force(6.0 * PA_PER_BAR, 0.0);
        assert!((f6 - 1800.0).abs() < 50.0, "{f6}");
        // Zero force near 28 % contraction at 6 bar.
        let f27 = m.force(6.0 * PA_PER_BAR, 0.27);
        let f29 = m.force(6.0 * PA_PER_BAR, 0.29);
        assert!(f27 > 0.0 && f29 == 0.0, "{f27} {f29}");
        // More pressure pulls harder; more contraction pulls less.
        assert!(m.force(4.0 * PA_PER_BAR, 0.1) > m.force(3.0 * PA_PER_BAR, 0.1));
        assert!(m.force(4.0 * PA_PER_BAR, 0.15) < m.force(4.0 * PA_PER_BAR, 0.1));
        assert_eq!(m.force(0.0, 0.2), 0.0);
    }
}
