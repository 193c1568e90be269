//! P-type iterative learning control (paper B's baseline).
//!
//! ```text
//! u_{j+1}(t) = Q[ u_j(t) + p e_j(t + λ) ],    λ = 0 (paper B) or 1 (one-step lead)
//! ```
//!
//! One iteration `j` is one wavelength of the periodic setpoint, `N` samples. During an
//! iteration [`Ilc::step`] plays `u_j(t)` back and records `e_j(t) = s(t) − y(t)`; after
//! the `N`-th sample the whole next input `u_{j+1}` is computed in place.
//!
//! # Timing and the lead
//! At sample `t` the caller passes the measurement `y(t)`, which the input of sample
//! `t − 1` produced, and gets `u(t)`. For a plant with one sample of delay (every
//! sampled plant without direct feed-through) `u_j(t)` first shows in `e_j(t + 1)`, so
//! the classical convergence condition `|1 − p·CB| < 1` holds for the one-step-lead
//! update ([`IlcSettings::lead`]); paper B's literal `u_old(t) + p e_old(t)` is the
//! default. With the lead, the last sample's update uses `e_j(N − 1)` again (the sample
//! after the wavelength is not part of it).
//!
//! # Q-filter
//! Optional zero-phase first-order low-pass: a forward pass `y_t = a y_{t−1} + (1 − a)x_t`
//! then the same backwards, in place, both started at the end sample (unit DC gain, no
//! phase lag, amplitude `(1 − a)²/|1 − a e^{−jω}|²`). It trades the final error for
//! robustness to unmodelled high-frequency dynamics.
//!
//! # Storage
//! The input and error buffers are either fixed arrays (`Ilc<[f64; N]>`, [`Ilc::new`]),
//! caller-provided slices (`Ilc<&mut [f64]>`, [`Ilc::from_slices`]; no heap), or any
//! other buffer the caller owns ([`Ilc::with_buffers`]).

use crate::error::{require, AdaptError, StepStatus};

/// The optional Q-filter.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum QFilter {
    /// `Q = 1` (paper B).
    #[default]
    None,
    /// Zero-phase first-order low-pass with pole `a ∈ [0, 1)` (see the module docs).
    ZeroPhaseFirstOrder {
        /// Pole `a`; 0 passes everything.
        pole: f64,
    },
}

/// ILC settings.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct IlcSettings {
    /// Learning gain `p`. Default 20 (paper B).
    pub gain: f64,
    /// Use `e_j(t + 1)` (one-step lead). Default false (paper B's `e_old(t)`).
    pub lead: bool,
    /// Q-filter. Default none (paper B).
    pub q_filter: QFilter,
    /// Output limits applied to the stored input. Default 0–10 V (paper B: the
    /// regulators' command range).
    pub output_min: f64,
    /// Upper output limit. Default 10 V (paper B).
    pub output_max: f64,
}

impl Default for IlcSettings {
    fn default() -> Self {
        IlcSettings {
            gain: 20.0,
            lead: false,
            q_filter: QFilter::None,
            output_min: 0.0,
            output_max: 10.0,
        }
    }
}

impl IlcSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), AdaptError> {
        require(self.gain.is_finite(), "gain", "finite")?;
        if let QFilter::ZeroPhaseFirstOrder { pole } = self.q_filter {
            require((0.0..1.0).contains(&pole), "q_filter.pole", "in [0, 1)")?;
        }
        require(
            !self.output_min.is_nan()
                && !self.output_max.is_nan()
                && self.output_min < self.output_max,
            "output_min",
            "below output_max",
        )
    }
}

/// One ILC sample's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IlcOutput {
    /// The input for this sample, `u_j(t)`.
    pub u: f64,
    /// The sample index `t` within the iteration.
    pub sample: usize,
    /// The iteration `j` this sample belongs to.
    pub iteration: usize,
    /// True on the last sample of an iteration (the next input has been learnt).
    pub iteration_done: bool,
    /// `HeldNonFinite` when the measurement or setpoint was NaN or infinite (the last
    /// good error was recorded instead).
    pub status: StepStatus,
}

/// A P-type ILC over buffers `S` (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Ilc<S> {
    settings: IlcSettings,
    u: S,
    e: S,
    t: usize,
    iteration: usize,
    last_e: f64,
    sum_sq: f64,
    last_rms: Option<f64>,
}

impl<const N: usize> Ilc<[f64; N]> {
    /// An ILC for `N` samples per wavelength with fixed buffers, starting from `u₀ = 0`.
    pub fn new(settings: IlcSettings) -> Result<Self, AdaptError> {
        Self::with_buffers([0.0; N], [0.0; N], settings)
    }
}

impl<'a> Ilc<&'a mut [f64]> {
    /// An ILC over caller-provided buffers of equal length (one wavelength); `input`
    /// holds `u₀` (e.g. zeros or a feedforward guess).
    pub fn from_slices(
        input: &'a mut [f64],
        error: &'a mut [f64],
        settings: IlcSettings,
    ) -> Result<Self, AdaptError> {
        Self::with_buffers(input, error, settings)
    }
}

impl<S: AsRef<[f64]> + AsMut<[f64]>> Ilc<S> {
    /// An ILC over any owned or borrowed buffers of equal length (one wavelength);
    /// `u` holds `u₀`.
    pub fn with_buffers(u: S, e: S, settings: IlcSettings) -> Result<Self, AdaptError> {
        settings.validate()?;
        let n = u.as_ref().len();
        if n == 0 {
            return Err(AdaptError::Empty);
        }
        if e.as_ref().len() != n {
            return Err(AdaptError::LengthMismatch {
                expected: n,
                found: e.as_ref().len(),
            });
        }
        if !u.as_ref().iter().all(|v| v.is_finite()) {
            return Err(AdaptError::NonFinite);
        }
        Ok(Ilc {
            settings,
            u,
            e,
            t: 0,
            iteration: 0,
            last_e: 0.0,
            sum_sq: 0.0,
            last_rms: None,
        })
    }

    /// The settings in force.
    pub fn settings(&self) -> &IlcSettings {
        &self.settings
    }

    /// Samples per iteration.
    pub fn len(&self) -> usize {
        self.u.as_ref().len()
    }

    /// Always false (buffers are checked non-empty).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Iterations completed.
    pub fn iteration(&self) -> usize {
        self.iteration
    }

    /// The input being played in this iteration (the learnt one after an iteration ends).
    pub fn input(&self) -> &[f64] {
        self.u.as_ref()
    }

    /// RMS error of the last completed iteration.
    pub fn last_iteration_rms(&self) -> Option<f64> {
        self.last_rms
    }

    /// Starts learning again from the constant input `u0`: the first iteration, the
    /// first sample, the error forgotten.
    pub fn restart(&mut self, u0: f64) {
        self.u.as_mut().fill(u0);
        self.e.as_mut().fill(0.0);
        self.t = 0;
        self.iteration = 0;
        self.last_e = 0.0;
        self.sum_sq = 0.0;
        self.last_rms = None;
    }

    /// One sample: records `e(t) = setpoint − measurement`, returns `u_j(t)`; after the
    /// last sample of the wavelength learns `u_{j+1}`. Does not allocate.
    pub fn step(&mut self, setpoint: f64, measurement: f64) -> IlcOutput {
        let mut status = StepStatus::Ok;
        let e = if setpoint.is_finite() && measurement.is_finite() {
            setpoint - measurement
        } else {
            status = StepStatus::HeldNonFinite;
            self.last_e
        };
        self.last_e = e;
        let t = self.t;
        let iteration = self.iteration;
        self.e.as_mut()[t] = e;
        self.sum_sq += e * e;
        let u = self.u.as_ref()[t];
        self.t += 1;
        let done = self.t == self.len();
        if done {
            self.learn();
            self.last_rms = Some(libm::sqrt(self.sum_sq / self.len() as f64));
            self.sum_sq = 0.0;
            self.t = 0;
            self.iteration += 1;
        }
        IlcOutput {
            u,
            sample: t,
            iteration,
            iteration_done: done,
            status,
        }
    }

    /// `u ← clamp(Q[u + p e(t + lead)])`, in place.
    fn learn(&mut self) {
        let s = self.settings;
        let n = self.len();
        let e = self.e.as_ref();
        let u = self.u.as_mut();
        for t in 0..n {
            let k = if s.lead { (t + 1).min(n - 1) } else { t };
            u[t] += s.gain * e[k];
        }
        if let QFilter::ZeroPhaseFirstOrder { pole } = s.q_filter {
            zero_phase_first_order(u, pole);
        }
        for v in u.iter_mut() {
            *v = if v.is_finite() {
                v.clamp(s.output_min, s.output_max)
            } else {
                0.0f64.clamp(s.output_min, s.output_max)
            };
        }
    }
}

/// Forward–backward first-order low-pass in place, each pass started at its first
/// sample's value (no start-up transient for a constant signal).
pub fn zero_phase_first_order(x: &mut [f64], pole: f64) {
    if x.is_empty() {
        return;
    }
    let b = 1.0 - pole;
    let mut y = x[0];
    for v in x.iter_mut() {
        y = pole * y + b * *v;
        *v = y;
    }
    let mut y = x[x.len() - 1];
    for v in x.iter_mut().rev() {
        y = pole * y + b * *v;
        *v = y;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const N: usize = 100;

    fn setpoint(t: usize) -> f64 {
        libm::sin(2.0 * core::f64::consts::PI * t as f64 / N as f64)
    }

    /// Iterations of `x_{t+1} = a x_t + b u_t`, `a = 0.3`, `b = 0.025`, `y = x`, reset to
    /// 0 at the start of each iteration; returns each iteration's RMS error.
    fn run<S: AsRef<[f64]> + AsMut<[f64]>>(ilc: &mut Ilc<S>, iterations: usize) -> [f64; 40] {
        let mut rms = [0.0; 40];
        for j in 0..iterations {
            let mut x = 0.0;
            for t in 0..N {
                let out = ilc.step(setpoint(t), x);
                assert_eq!((out.sample, out.iteration), (t, j));
                x = 0.3 * x + 0.025 * out.u;
            }
            rms[j] = ilc.last_iteration_rms().unwrap();
        }
        rms
    }

    fn unlimited() -> IlcSettings {
        IlcSettings {
            lead: true,
            output_min: -1e3,
            output_max: 1e3,
            ..IlcSettings::default()
        }
    }

    #[test]
    fn error_decreases_over_iterations_when_the_convergence_condition_holds() {
        // Lifted error map e_{j+1} = (I − pG) e_j with G lower-triangular Toeplitz of
        // Markov parameters b aᵏ. Asymptotic condition |1 − p b| = 0.5 < 1; monotone
        // condition ‖I − pG‖₁ = ‖I − pG‖∞ ≤ |1 − pb| + pb·a/(1 − a) ≈ 0.71 < 1, so the
        // RMS error must fall at every iteration (a slow plant, a = 0.9, would meet
        // only the first and show the classical transient growth).
        let mut ilc = Ilc::<[f64; N]>::new(unlimited()).unwrap();
        let rms = run(&mut ilc, 40);
        for j in 1..40 {
            assert!(
                rms[j] < rms[j - 1] || rms[j] < 1e-12,
                "iteration {j}: {} ≥ {}",
                rms[j],
                rms[j - 1]
            );
        }
        // The first sample's error (x₀ = 0, s(0) = 0) is zero; all others are learnt.
        assert!(rms[39] < 1e-6 * rms[0], "{} vs {}", rms[39], rms[0]);
    }

    #[test]
    fn slices_and_arrays_give_the_same_iterations() {
        let mut a = Ilc::<[f64; N]>::new(unlimited()).unwrap();
        let (mut u, mut e) = ([0.0; N], [0.0; N]);
        let mut b = Ilc::from_slices(&mut u, &mut e, unlimited()).unwrap();
        assert_eq!(run(&mut a, 10), run(&mut b, 10));
        assert_eq!(a.input(), b.input());
    }

    #[test]
    fn q_filter_has_unit_dc_gain_and_still_learns() {
        let mut c = [3.0; 50];
        zero_phase_first_order(&mut c, 0.7);
        assert!(c.iter().all(|v| (v - 3.0).abs() < 1e-12));
        // Zero phase: a symmetric bump stays symmetric.
        let mut bump = [0.0; 21];
        bump[10] = 1.0;
        zero_phase_first_order(&mut bump, 0.5);
        for k in 0..10 {
            assert!((bump[10 - k] - bump[10 + k]).abs() < 1e-3, "{bump:?}");
        }
        let s = IlcSettings {
            q_filter: QFilter::ZeroPhaseFirstOrder { pole: 0.3 },
            ..unlimited()
        };
        let mut ilc = Ilc::<[f64; N]>::new(s).unwrap();
        let rms = run(&mut ilc, 30);
        assert!(rms[29] < 0.2 * rms[0], "{} vs {}", rms[29], rms[0]);
    }

    #[test]
    fn output_limits_hold() {
        let s = IlcSettings {
            lead: true,
            ..IlcSettings::default()
        };
        let mut ilc = Ilc::<[f64; N]>::new(s).unwrap();
        run(&mut ilc, 5);
        assert!(ilc.input().iter().all(|u| (0.0..=10.0).contains(u)));
    }

    #[test]
    fn non_finite_measurements_never_produce_nan() {
        let mut ilc = Ilc::<[f64; 4]>::new(unlimited()).unwrap();
        let mut n_held = 0;
        for k in 0..40 {
            let y = if k % 3 == 0 {
                f64::NAN
            } else if k % 5 == 0 {
                f64::INFINITY
            } else {
                0.1
            };
            let out = ilc.step(1.0, y);
            assert!(out.u.is_finite());
            n_held += (out.status == StepStatus::HeldNonFinite) as usize;
        }
        assert!(n_held > 10);
        assert!(ilc.input().iter().all(|u| u.is_finite()));
        let (mut u, mut e) = ([0.0; 3], [0.0; 4]);
        assert!(matches!(
            Ilc::from_slices(&mut u, &mut e, IlcSettings::default()),
            Err(AdaptError::LengthMismatch { .. })
        ));
    }
}
