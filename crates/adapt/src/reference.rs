//! Reference generators: step sequences (paper A), sines (papers A and B) and paper B's
//! Table 3 waveforms, each a [`Reference`] that a controller can preview.
//!
//! They borrow their data, so the same code runs without a heap: a firmware keeps its
//! step list in a `static`, the scenario runner in a `Vec`.

use crate::controller::Reference;
use nalgebra::SVector;

/// Piecewise-constant goals: `goals[i]` from `i · hold` seconds on, the last one after
/// the sequence ends (and the first before it starts).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Steps<'a, const NR: usize> {
    /// Goal rows, in order (at least one).
    pub goals: &'a [[f64; NR]],
    /// Time each row is held, s (> 0).
    pub hold: f64,
}

impl<const NR: usize> Steps<'_, NR> {
    /// Index of the row in force at `t`.
    pub fn index(&self, t: f64) -> usize {
        // NaN and times before the start give the first row.
        if self.goals.is_empty() || t.is_nan() || t <= 0.0 {
            return 0;
        }
        let i = libm::floor(t / self.hold);
        if i >= self.goals.len() as f64 {
            self.goals.len() - 1
        } else {
            i as usize
        }
    }

    /// Length of the whole sequence, s.
    pub fn duration(&self) -> f64 {
        self.goals.len() as f64 * self.hold
    }
}

impl<const NR: usize> Reference<NR> for Steps<'_, NR> {
    fn at(&self, t: f64) -> SVector<f64, NR> {
        match self.goals.get(self.index(t)) {
            Some(row) => SVector::from(*row),
            None => SVector::zeros(),
        }
    }
}

/// `offset + amplitude · sin(2π f t + phase)` on every channel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sine<const NR: usize> {
    /// Amplitude of each channel.
    pub amplitude: [f64; NR],
    /// Frequency of each channel, Hz (0 holds the channel at `offset + amplitude · sin(phase)`).
    pub frequency: [f64; NR],
    /// Phase of each channel, rad.
    pub phase: [f64; NR],
    /// Offset of each channel.
    pub offset: [f64; NR],
}

impl<const NR: usize> Sine<NR> {
    /// Sines of `amplitude` and `frequency` per channel, no phase, no offset.
    pub fn new(amplitude: [f64; NR], frequency: [f64; NR]) -> Self {
        Sine {
            amplitude,
            frequency,
            phase: [0.0; NR],
            offset: [0.0; NR],
        }
    }
}

impl<const NR: usize> Reference<NR> for Sine<NR> {
    fn at(&self, t: f64) -> SVector<f64, NR> {
        SVector::from_fn(|i, _| {
            self.offset[i]
                + self.amplitude[i]
                    * libm::sin(2.0 * core::f64::consts::PI * self.frequency[i] * t + self.phase[i])
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_switch_at_multiples_of_the_hold() {
        let s = Steps {
            goals: &[[0.0], [1.0], [-1.0]],
            hold: 2.0,
        };
        assert_eq!(s.at(-1.0)[0], 0.0);
        assert_eq!(s.at(1.999)[0], 0.0);
        assert_eq!(s.at(2.0)[0], 1.0);
        assert_eq!(s.at(5.0)[0], -1.0);
        assert_eq!(s.at(100.0)[0], -1.0);
        assert_eq!(s.at(f64::INFINITY)[0], -1.0);
        assert_eq!(s.at(f64::NAN)[0], 0.0);
        assert_eq!(s.duration(), 6.0);
    }

    #[test]
    fn sine_quarter_period_is_the_peak() {
        let s = Sine {
            offset: [0.1, 0.0],
            ..Sine::new([0.2, 1.0], [0.05, 0.0])
        };
        assert!((s.at(5.0)[0] - 0.3).abs() < 1e-12);
        assert!((s.at(20.0)[0] - 0.1).abs() < 1e-12);
        assert_eq!(s.at(7.0)[1], 0.0);
    }
}
