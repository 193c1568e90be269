//! Seeded, deterministic random numbers without `std`: sensor noise here, particle
//! swarms in `softctl-adapt`.
//!
//! The generator is xoshiro256++ (Blackman & Vigna, 2019) seeded through SplitMix64, the
//! seeding its authors recommend; normal deviates use the Box–Muller transform. The same
//! seed gives the same stream on every platform.

use nalgebra::SVector;

/// xoshiro256++ pseudo-random generator: 32 bytes of state, period 2²⁵⁶ − 1.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rng {
    s: [u64; 4],
}

impl Rng {
    /// A generator whose whole stream is fixed by `seed`.
    pub fn new(seed: u64) -> Self {
        let mut sm = seed;
        let mut next = || {
            sm = sm.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = sm;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        };
        Rng {
            s: [next(), next(), next(), next()],
        }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform_in(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal deviate (Box–Muller; one of the pair is discarded, which keeps
    /// the generator's state the only state).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]: ln is finite
        let u2 = self.uniform();
        libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(2.0 * core::f64::consts::PI * u2)
    }
}

/// Additive white Gaussian sensor noise with a standard deviation per output.
#[derive(Clone, Debug)]
pub struct SensorNoise<const NY: usize> {
    /// Standard deviation of each output's noise, in that output's unit.
    pub std_dev: SVector<f64, NY>,
    rng: Rng,
}

impl<const NY: usize> SensorNoise<NY> {
    /// Noise with the given standard deviations and seed.
    pub fn new(std_dev: SVector<f64, NY>, seed: u64) -> Self {
        SensorNoise {
            std_dev,
            rng: Rng::new(seed),
        }
    }

    /// `y` plus one draw of noise.
    pub fn corrupt(&mut self, y: &SVector<f64, NY>) -> SVector<f64, NY> {
        let mut out = *y;
        for i in 0..NY {
            if self.std_dev[i] > 0.0 {
                out[i] += self.std_dev[i] * self.rng.normal();
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_other_seed_other_stream() {
        let (mut a, mut b, mut c) = (Rng::new(7), Rng::new(7), Rng::new(8));
        for _ in 0..100 {
            let x = a.next_u64();
            assert_eq!(x, b.next_u64());
            assert_ne!(x, c.next_u64());
        }
    }

    #[test]
    fn xoshiro_matches_reference_implementation() {
        // State {1, 2, 3, 4}: first outputs of the reference C code xoshiro256plusplus.c.
        let mut r = Rng { s: [1, 2, 3, 4] };
        let expected = [41943041u64, 58720359, 3588806011781223, 3591011842654386];
        for e in expected {
            assert_eq!(r.next_u64(), e);
        }
    }

    #[test]
    fn normal_has_unit_moments() {
        let mut r = Rng::new(42);
        let n = 200_000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let x = r.normal();
            s1 += x;
            s2 += x * x;
        }
        let mean = s1 / n as f64;
        let var = s2 / n as f64 - mean * mean;
        // Standard errors: 1/√n ≈ 0.0022 for the mean, √(2/n) ≈ 0.0032 for the variance.
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.015, "variance {var}");
    }

    #[test]
    fn uniform_stays_in_range_with_the_right_mean() {
        let mut r = Rng::new(1);
        let n = 100_000;
        let mut s = 0.0;
        for _ in 0..n {
            let u = r.uniform_in(-2.0, 3.0);
            assert!((-2.0..3.0).contains(&u));
            s += u;
        }
        assert!((s / n as f64 - 0.5).abs() < 0.02);
    }
}
