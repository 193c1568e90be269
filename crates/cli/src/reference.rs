//! Reference trajectories: step sequences (paper A) and sines (papers A and B).

/// A piecewise-constant goal: `values[i]` from `i · hold` seconds on.
#[derive(Clone, Debug, PartialEq)]
pub struct StepSequence {
    /// Goal values, in order.
    pub values: Vec<f64>,
    /// Time each value is held, s.
    pub hold: f64,
}

impl StepSequence {
    /// The goal at time `t` (the last value after the sequence ends).
    pub fn at(&self, t: f64) -> f64 {
        if self.values.is_empty() {
            return 0.0;
        }
        let i = if t <= 0.0 {
            0
        } else {
            (t / self.hold).floor() as usize
        };
        self.values[i.min(self.values.len() - 1)]
    }

    /// Duration of the whole sequence, s.
    pub fn duration(&self) -> f64 {
        self.values.len() as f64 * self.hold
    }
}

/// `offset + amplitude · sin(2π f t + phase)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sine {
    /// Amplitude.
    pub amplitude: f64,
    /// Frequency, Hz.
    pub frequency: f64,
    /// Phase, rad.
    pub phase: f64,
    /// Offset.
    pub offset: f64,
}

impl Sine {
    /// The value at time `t`.
    pub fn at(&self, t: f64) -> f64 {
        self.offset
            + self.amplitude * (2.0 * std::f64::consts::PI * self.frequency * t + self.phase).sin()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_switch_at_multiples_of_the_hold() {
        let s = StepSequence {
            values: vec![0.0, 1.0, -1.0],
            hold: 2.0,
        };
        assert_eq!(s.at(-1.0), 0.0);
        assert_eq!(s.at(1.999), 0.0);
        assert_eq!(s.at(2.0), 1.0);
        assert_eq!(s.at(5.0), -1.0);
        assert_eq!(s.at(100.0), -1.0);
        assert_eq!(s.duration(), 6.0);
    }

    #[test]
    fn sine_quarter_period_is_the_peak() {
        let s = Sine {
            amplitude: 0.2,
            frequency: 0.05,
            phase: 0.0,
            offset: 0.1,
        };
        assert!((s.at(5.0) - 0.3).abs() < 1e-12);
        assert!((s.at(20.0) - 0.1).abs() < 1e-12);
    }
}
