//! Muscle identification by particle swarm (paper B): fit Eq 8's `(P₁, P₂, P₃)` to
//! recorded length trajectories.
//!
//! ```text
//! ẍ + P₁ x + P₂ ẋ = P₃ U                                              (Eq 8)
//! fitness(P) = Σ_muscles RMSE(simulated length − recorded length)
//! ```
//!
//! # Simulation of a candidate
//! Each candidate is simulated with the **exact zero-order-hold** discretisation of
//! Eq 8 at the recording's sample time ([`softctl_plant::zoh`]): the recorded voltage is a
//! sampled command held between samples, so ZOH is exact for it, costs one 2 × 2
//! matrix exponential per candidate (negligible against thousands of samples) and then
//! six multiply–adds per sample. RK4 would be approximate for the same data and cost
//! four model evaluations per sample. The fitness simulates every muscle of a
//! recording, and four particles, side by side (independent recursions interleaved,
//! each with its own operations in its own order, so the values are the same to the
//! bit as one at a time).
//!
//! Sample `k` is at `t_k = k·dt`; `voltage[k]` is held over `[t_k, t_{k+1})`. The
//! simulation starts from the recorded initial state `x₀ = [length[0], v₀]`, where the
//! initial velocity `v₀` is part of [`MuscleRecord`] (zero by [`MuscleRecord::new`]: a
//! recording that starts at rest). The RMSE runs over all samples. The fitness loop is
//! allocation-free and the data are borrowed slices.
//!
//! # Setups (paper B)
//! - Single model: one parameter set for all four muscles, [`identify_single`].
//! - Dual model: the upper pair (PAMs 1–2) and the lower pair (PAMs 3–4) each get their
//!   own set, fitted by two swarms stepped side by side, [`identify_dual`].
//!
//! # Excitation ([`Excitation`])
//! Paper B drives the upper pair with a sine of amplitude 2 at 0.05 Hz, twice (40 s),
//! and the lower pair with the same sine inverted. The paper does not give the offset;
//! here it is 5 V (assumed: the middle of the regulators' 0–10 V command range, so that
//! the ±2 V swing stays inside it). A recording starting at the equilibrium for 5 V is
//! the natural operating point.

use crate::error::{require, AdaptError};
use crate::pso::{Bounds, PsoResult, PsoSettings, Swarm};
use softctl_plant::pam_linear::PamLinear;

/// One muscle's recording: lengths (scaled, `[0, 10]`) and the voltages commanded at the
/// same instants, at a fixed rate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MuscleRecord<'a> {
    /// Measured length at each sample.
    pub length: &'a [f64],
    /// Commanded voltage at each sample, held until the next.
    pub voltage: &'a [f64],
    /// Length rate at the first sample (scaled units per second).
    pub initial_velocity: f64,
}

impl<'a> MuscleRecord<'a> {
    /// A recording that starts at rest (`v₀ = 0`).
    pub fn new(length: &'a [f64], voltage: &'a [f64]) -> Self {
        MuscleRecord {
            length,
            voltage,
            initial_velocity: 0.0,
        }
    }

    /// Equal, non-empty lengths and finite values.
    pub fn validate(&self) -> Result<(), AdaptError> {
        if self.length.is_empty() {
            return Err(AdaptError::Empty);
        }
        if self.voltage.len() != self.length.len() {
            return Err(AdaptError::LengthMismatch {
                expected: self.length.len(),
                found: self.voltage.len(),
            });
        }
        let finite = self
            .length
            .iter()
            .chain(self.voltage)
            .all(|v| v.is_finite());
        if !finite || !self.initial_velocity.is_finite() {
            return Err(AdaptError::NonFinite);
        }
        Ok(())
    }
}

/// `M` muscles recorded at the same sample time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Recording<'a, const M: usize> {
    /// Sample time in seconds.
    pub dt: f64,
    /// The muscles' recordings.
    pub muscles: [MuscleRecord<'a>; M],
}

impl<const M: usize> Recording<'_, M> {
    /// Checks the sample time and every muscle.
    pub fn validate(&self) -> Result<(), AdaptError> {
        require(self.dt > 0.0 && self.dt.is_finite(), "dt", "finite and > 0")?;
        require(M >= 1, "muscles", "at least one")?;
        for m in &self.muscles {
            m.validate()?;
        }
        Ok(())
    }
}

/// The ZOH model of Eq 8 at one sample time, as six scalars.
#[derive(Clone, Copy, Debug)]
struct Discrete2 {
    a: [[f64; 2]; 2],
    b: [f64; 2],
}

impl Discrete2 {
    fn new(model: &PamLinear, dt: f64) -> Self {
        let d = softctl_plant::zoh(&model.state_space(), dt);
        Discrete2 {
            a: [[d.a[(0, 0)], d.a[(0, 1)]], [d.a[(1, 0)], d.a[(1, 1)]]],
            b: [d.b[(0, 0)], d.b[(1, 0)]],
        }
    }

    /// One sample of the recursion: `[x, v]` at the next sample under the held `u`.
    #[inline(always)]
    fn step(&self, x: f64, v: f64, u: f64) -> (f64, f64) {
        (
            self.a[0][0] * x + self.a[0][1] * v + self.b[0] * u,
            self.a[1][0] * x + self.a[1][1] * v + self.b[1] * u,
        )
    }

    fn rmse(&self, rec: &MuscleRecord) -> f64 {
        let n = rec.length.len().min(rec.voltage.len());
        if n == 0 {
            return f64::INFINITY;
        }
        let (mut x, mut v) = (rec.length[0], rec.initial_velocity);
        let mut sum = 0.0;
        for (y, u) in rec.length[..n].iter().zip(&rec.voltage[..n]) {
            let e = x - y;
            sum += e * e;
            (x, v) = self.step(x, v, *u);
        }
        libm::sqrt(sum / n as f64)
    }

    /// `Σ_m rmse(muscle m)` for each of `K` models, to the bit what summing
    /// [`Self::rmse`] in muscle order gives. Recordings of one length run side by side,
    /// one sample of every model and muscle per step: each recursion is a chain of
    /// dependent multiply–adds, and `K · M` independent chains keep the floating-point
    /// units busy where one waits on each result. The models are the innermost loop:
    /// for each muscle, the `K` recursions read the same sample and apply their own
    /// coefficients, independent operations the compiler can put in vector lanes
    /// (each chain's own operations and their order are unchanged).
    fn rmse_sums<const K: usize, const M: usize>(
        models: &[Discrete2; K],
        muscles: &[MuscleRecord; M],
    ) -> [f64; K] {
        let n = muscles[0].length.len().min(muscles[0].voltage.len());
        let same = muscles
            .iter()
            .all(|m| m.length.len().min(m.voltage.len()) == n);
        if n == 0 || !same {
            return core::array::from_fn(|p| muscles.iter().map(|m| models[p].rmse(m)).sum());
        }
        let length: [&[f64]; M] = core::array::from_fn(|i| &muscles[i].length[..n]);
        let voltage: [&[f64]; M] = core::array::from_fn(|i| &muscles[i].voltage[..n]);
        let mut x: [[f64; K]; M] = core::array::from_fn(|i| [length[i][0]; K]);
        let mut v: [[f64; K]; M] = core::array::from_fn(|i| [muscles[i].initial_velocity; K]);
        let mut sum = [[0.0; K]; M];
        for k in 0..n {
            for i in 0..M {
                let (y, u) = (length[i][k], voltage[i][k]);
                let (x, v, sum) = (&mut x[i], &mut v[i], &mut sum[i]);
                for p in 0..K {
                    let e = x[p] - y;
                    sum[p] += e * e;
                    (x[p], v[p]) = models[p].step(x[p], v[p], u);
                }
            }
        }
        core::array::from_fn(|p| sum.iter().map(|s| libm::sqrt(s[p] / n as f64)).sum())
    }
}

/// RMSE between `model`'s simulated length and one muscle's recording (see the module
/// docs for the conventions). `+∞` for an empty record.
pub fn rmse(model: &PamLinear, dt: f64, record: &MuscleRecord) -> f64 {
    Discrete2::new(model, dt).rmse(record)
}

/// Paper B's fitness: the sum over the recording's muscles of the RMSE of one model
/// `[P₁, P₂, P₃]`. Allocation-free; one matrix exponential per call.
pub fn fitness<const M: usize>(params: &[f64; 3], recording: &Recording<M>) -> f64 {
    let d = Discrete2::new(&PamLinear::from_array(*params), recording.dt);
    Discrete2::rmse_sums(&[d], &recording.muscles)[0]
}

/// Particles whose fitness runs side by side (the lanes of [`Discrete2::rmse_sums`]).
const LANES: usize = 4;

/// [`fitness`] of each particle in `params` into `out` (the same values to the bit),
/// [`LANES`] particles at a time side by side (a shorter chunk two, then one at a time).
fn fitness_chunk<const M: usize>(params: &[[f64; 3]], recording: &Recording<M>, out: &mut [f64]) {
    let model = |p: &[f64; 3]| Discrete2::new(&PamLinear::from_array(*p), recording.dt);
    for (now, o) in params.chunks(LANES).zip(out.chunks_mut(LANES)) {
        match now {
            [p, q, r, s] => {
                let models = [model(p), model(q), model(r), model(s)];
                o.copy_from_slice(&Discrete2::rmse_sums(&models, &recording.muscles));
            }
            [p, q, rest @ ..] => {
                let pair = Discrete2::rmse_sums(&[model(p), model(q)], &recording.muscles);
                o[..2].copy_from_slice(&pair);
                for (p, f) in rest.iter().zip(&mut o[2..]) {
                    *f = fitness(p, recording);
                }
            }
            _ => {
                for (p, f) in now.iter().zip(o) {
                    *f = fitness(p, recording);
                }
            }
        }
    }
}

/// Simulates Eq 8 under a held voltage sequence into `length_out` (ZOH, exact), from
/// `x0 = [length, velocity]`. For generating test data and replaying a fitted model.
pub fn simulate(
    model: &PamLinear,
    dt: f64,
    x0: [f64; 2],
    voltage: &[f64],
    length_out: &mut [f64],
) -> Result<(), AdaptError> {
    if voltage.len() != length_out.len() {
        return Err(AdaptError::LengthMismatch {
            expected: voltage.len(),
            found: length_out.len(),
        });
    }
    require(dt > 0.0 && dt.is_finite(), "dt", "finite and > 0")?;
    let d = Discrete2::new(model, dt);
    let (mut x, mut v) = (x0[0], x0[1]);
    for (y, u) in length_out.iter_mut().zip(voltage) {
        *y = x;
        (x, v) = d.step(x, v, *u);
    }
    Ok(())
}

/// Paper B's excitation signal.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Excitation {
    /// Sine amplitude, volts. Default 2 (paper B).
    pub amplitude: f64,
    /// Sine frequency, Hz. Default 0.05 (paper B).
    pub frequency_hz: f64,
    /// Number of periods. Default 2 (paper B: "twice").
    pub periods: f64,
    /// Operating point, volts. Default 5 (assumed: mid-range of 0–10 V; see the module
    /// docs).
    pub offset: f64,
}

impl Default for Excitation {
    fn default() -> Self {
        Excitation {
            amplitude: 2.0,
            frequency_hz: 0.05,
            periods: 2.0,
            offset: 5.0,
        }
    }
}

impl Excitation {
    /// Signal length, seconds (40 s by default).
    pub fn duration(&self) -> f64 {
        self.periods / self.frequency_hz
    }

    /// The upper pair's voltage at `t` (the lower pair's is `2·offset − upper`).
    pub fn upper(&self, t: f64) -> f64 {
        self.offset
            + self.amplitude * libm::sin(2.0 * core::f64::consts::PI * self.frequency_hz * t)
    }

    /// The lower pair's voltage at `t`: the same sine inverted.
    pub fn lower(&self, t: f64) -> f64 {
        2.0 * self.offset - self.upper(t)
    }

    /// Voltages of PAMs 1–4 at `t` (upper, upper, lower, lower).
    pub fn voltages(&self, t: f64) -> [f64; 4] {
        let (u, l) = (self.upper(t), self.lower(t));
        [u, u, l, l]
    }

    /// Fills the upper and lower sequences sampled at `k·dt`.
    pub fn fill(&self, dt: f64, upper: &mut [f64], lower: &mut [f64]) {
        for (k, (u, l)) in upper.iter_mut().zip(lower.iter_mut()).enumerate() {
            let t = k as f64 * dt;
            *u = self.upper(t);
            *l = self.lower(t);
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), AdaptError> {
        require(self.amplitude.is_finite(), "amplitude", "finite")?;
        require(
            self.frequency_hz > 0.0 && self.frequency_hz.is_finite(),
            "frequency_hz",
            "finite and > 0",
        )?;
        require(
            self.periods > 0.0 && self.periods.is_finite(),
            "periods",
            "finite and > 0",
        )?;
        require(self.offset.is_finite(), "offset", "finite")
    }
}

/// Identification settings: the swarm's and the search box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdentifySettings {
    /// Swarm settings. Default paper B's (`W = 0.9`, `C₁ = C₂ = 2`, 20 iterations).
    pub pso: PsoSettings,
    /// Search box for `[P₁, P₂, P₃]`. Default `[0, 2]` each (assumed: Table 2's values
    /// all lie in `(0, 1)`; non-negative keeps the model passive).
    pub bounds: Bounds<3>,
}

impl Default for IdentifySettings {
    fn default() -> Self {
        IdentifySettings {
            pso: PsoSettings::default(),
            bounds: Bounds::uniform(0.0, 2.0),
        }
    }
}

impl IdentifySettings {
    /// Checks the swarm settings and the box.
    pub fn validate(&self) -> Result<(), AdaptError> {
        self.pso.validate()?;
        self.bounds.validate()
    }
}

/// A fitted model and its swarm's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelFit {
    /// The fitted parameters.
    pub model: PamLinear,
    /// The swarm's best (fitness = sum of RMSEs).
    pub result: PsoResult<3>,
}

impl ModelFit {
    fn from(result: PsoResult<3>) -> Self {
        ModelFit {
            model: PamLinear::from_array(result.best),
            result,
        }
    }
}

/// The dual setup's two fits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DualFit {
    /// PAMs 1–2.
    pub upper: ModelFit,
    /// PAMs 3–4.
    pub lower: ModelFit,
}

/// Seed of the lower pair's swarm in the dual setup: a fixed offset from the upper's so
/// the two swarms draw different streams.
pub fn lower_seed(seed: u64) -> u64 {
    seed.wrapping_add(0x9E37_79B9_7F4A_7C15)
}

/// Single-model setup: one `(P₁, P₂, P₃)` for every recorded muscle, `N` particles.
pub fn identify_single<const N: usize, const M: usize>(
    recording: &Recording<M>,
    settings: &IdentifySettings,
) -> Result<ModelFit, AdaptError> {
    recording.validate()?;
    settings.validate()?;
    let mut swarm = Swarm::<N, 3>::new(settings.pso, settings.bounds)?;
    while !swarm.is_done() {
        swarm.step_chunks(LANES, |xs, out| fitness_chunk(xs, recording, out));
    }
    Ok(ModelFit::from(swarm.best()))
}

/// Dual-model setup: the upper and lower pairs each fitted by their own swarm, the two
/// stepped side by side (the lower one seeded with [`lower_seed`]).
pub fn identify_dual<const N: usize>(
    upper: &Recording<2>,
    lower: &Recording<2>,
    settings: &IdentifySettings,
) -> Result<DualFit, AdaptError> {
    run_dual::<N>(upper, lower, settings, |swarm, recording| {
        swarm.step_chunks(LANES, |xs, out| fitness_chunk(xs, recording, out));
    })
}

/// The two swarms of the dual setup, stepped together by `step` until done.
fn run_dual<const N: usize>(
    upper: &Recording<2>,
    lower: &Recording<2>,
    settings: &IdentifySettings,
    mut step: impl FnMut(&mut Swarm<N, 3>, &Recording<2>),
) -> Result<DualFit, AdaptError> {
    upper.validate()?;
    lower.validate()?;
    settings.validate()?;
    let mut su = Swarm::<N, 3>::new(settings.pso, settings.bounds)?;
    let lower_settings = PsoSettings {
        seed: lower_seed(settings.pso.seed),
        ..settings.pso
    };
    let mut sl = Swarm::<N, 3>::new(lower_settings, settings.bounds)?;
    while !su.is_done() {
        step(&mut su, upper);
        step(&mut sl, lower);
    }
    Ok(DualFit {
        upper: ModelFit::from(su.best()),
        lower: ModelFit::from(sl.best()),
    })
}

/// [`identify_single`] with the swarm's fitness evaluated in parallel; the same result.
#[cfg(feature = "parallel")]
pub fn identify_single_parallel<const N: usize, const M: usize>(
    recording: &Recording<M>,
    settings: &IdentifySettings,
) -> Result<ModelFit, AdaptError> {
    recording.validate()?;
    settings.validate()?;
    let mut swarm = Swarm::<N, 3>::new(settings.pso, settings.bounds)?;
    while !swarm.is_done() {
        swarm.step_chunks_parallel(LANES, |xs, out| fitness_chunk(xs, recording, out));
    }
    Ok(ModelFit::from(swarm.best()))
}

/// [`identify_dual`] with each swarm's fitness evaluated in parallel; the same result.
#[cfg(feature = "parallel")]
pub fn identify_dual_parallel<const N: usize>(
    upper: &Recording<2>,
    lower: &Recording<2>,
    settings: &IdentifySettings,
) -> Result<DualFit, AdaptError> {
    run_dual::<N>(upper, lower, settings, |swarm, recording| {
        swarm.step_chunks_parallel(LANES, |xs, out| fitness_chunk(xs, recording, out));
    })
}

/// Synthetic recordings of paper B's identification experiment, for tests, examples and
/// benchmarks: four muscles driven by [`Excitation`], each starting at rest at the
/// equilibrium for the offset voltage.
#[cfg(any(feature = "std", test))]
pub mod synthetic {
    use super::*;
    use nalgebra::{Vector1, Vector2};
    use std::vec::Vec;

    /// Owned lengths and voltages of PAMs 1–4.
    #[derive(Clone, Debug)]
    pub struct Data {
        /// Sample time, seconds.
        pub dt: f64,
        /// Lengths of PAMs 1–4.
        pub length: [Vec<f64>; 4],
        /// Voltages of PAMs 1–4.
        pub voltage: [Vec<f64>; 4],
    }

    impl Data {
        /// All four muscles.
        pub fn recording(&self) -> Recording<'_, 4> {
            Recording {
                dt: self.dt,
                muscles: core::array::from_fn(|i| {
                    MuscleRecord::new(&self.length[i], &self.voltage[i])
                }),
            }
        }

        /// PAMs 1–2.
        pub fn upper(&self) -> Recording<'_, 2> {
            Recording {
                dt: self.dt,
                muscles: core::array::from_fn(|i| {
                    MuscleRecord::new(&self.length[i], &self.voltage[i])
                }),
            }
        }

        /// PAMs 3–4.
        pub fn lower(&self) -> Recording<'_, 2> {
            Recording {
                dt: self.dt,
                muscles: core::array::from_fn(|i| {
                    MuscleRecord::new(&self.length[i + 2], &self.voltage[i + 2])
                }),
            }
        }
    }

    /// Noise-free data from `models` (one per PAM), integrated with RK4 at
    /// `substeps` per sample (independent of the identification's ZOH simulation).
    pub fn generate(
        models: [PamLinear; 4],
        excitation: &Excitation,
        dt: f64,
        substeps: usize,
    ) -> Data {
        let n = libm::round(excitation.duration() / dt) as usize;
        let mut length: [Vec<f64>; 4] = Default::default();
        let mut voltage: [Vec<f64>; 4] = Default::default();
        for (i, m) in models.iter().enumerate() {
            let mut x = Vector2::new(m.dc_gain() * excitation.offset, 0.0);
            for k in 0..n {
                let u = excitation.voltages(k as f64 * dt)[i];
                length[i].push(x[0]);
                voltage[i].push(u);
                x = softctl_plant::simulate_hold(
                    m,
                    k as f64 * dt,
                    &x,
                    &Vector1::new(u),
                    dt,
                    substeps,
                );
            }
        }
        Data {
            dt,
            length,
            voltage,
        }
    }

    /// Paper B's experiment at 100 Hz: single-model truth for every PAM.
    pub fn single_model() -> Data {
        generate([PamLinear::SINGLE; 4], &Excitation::default(), 0.01, 10)
    }

    /// Paper B's experiment at 100 Hz: Table 2's upper and lower models.
    pub fn dual_model() -> Data {
        let (u, l) = (PamLinear::UPPER, PamLinear::LOWER);
        generate([u, u, l, l], &Excitation::default(), 0.01, 10)
    }
}

#[cfg(test)]
mod tests {
    use super::synthetic::*;
    use super::*;

    fn rel_err(fit: &PamLinear, truth: &PamLinear) -> f64 {
        let (a, b) = (fit.to_array(), truth.to_array());
        (0..3)
            .map(|i| ((a[i] - b[i]) / b[i]).abs())
            .fold(0.0, f64::max)
    }

    /// The budget that recovers Table 2 within 1 %: constriction coefficients, 50 × 300.
    /// (The lower pair's heavily damped model is the hard one: scaling all three
    /// parameters together changes its 0.05 Hz response little, a long narrow valley
    /// that 150 iterations leave at 0.5–15 % depending on the seed; 300 reach < 0.5 %
    /// for seeds 0–4. The single model needs only 150.)
    fn accurate() -> IdentifySettings {
        IdentifySettings {
            pso: PsoSettings {
                iterations: 300,
                seed: 3,
                ..PsoSettings::constriction()
            },
            ..IdentifySettings::default()
        }
    }

    #[test]
    fn true_parameters_reproduce_the_rk4_data() {
        let data = single_model();
        let f = fitness(&PamLinear::SINGLE.to_array(), &data.recording());
        assert!(f < 1e-8, "fitness at the truth {f}");
        let mut off = PamLinear::SINGLE;
        off.p1 *= 1.01;
        assert!(fitness(&off.to_array(), &data.recording()) > 1e-3);
    }

    #[test]
    fn simulate_matches_the_recording() {
        let data = dual_model();
        let m = PamLinear::LOWER;
        let mut out = vec![0.0; data.length[2].len()];
        simulate(
            &m,
            data.dt,
            [data.length[2][0], 0.0],
            &data.voltage[2],
            &mut out,
        )
        .unwrap();
        let worst = out
            .iter()
            .zip(&data.length[2])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "{worst}");
        assert!(rmse(&m, data.dt, &data.recording().muscles[2]) < 1e-9);
    }

    #[test]
    fn excitation_is_papers_sine_pair() {
        let e = Excitation::default();
        assert_eq!(e.duration(), 40.0);
        let v = e.voltages(5.0); // quarter period: the sine's peak
        assert!((v[0] - 7.0).abs() < 1e-12 && (v[2] - 3.0).abs() < 1e-12 && v[0] == v[1]);
        assert!((e.upper(20.0) - 5.0).abs() < 1e-12);
    }

    #[test]
    fn single_model_recovers_table_2_within_one_percent() {
        let data = single_model();
        let fit = identify_single::<50, 4>(&data.recording(), &accurate()).unwrap();
        let err = rel_err(&fit.model, &PamLinear::SINGLE);
        assert!(err < 0.01, "relative error {err}: {fit:?}");
    }

    #[test]
    fn dual_model_recovers_table_2_within_one_percent() {
        let data = dual_model();
        let fit = identify_dual::<50>(&data.upper(), &data.lower(), &accurate()).unwrap();
        let eu = rel_err(&fit.upper.model, &PamLinear::UPPER);
        let el = rel_err(&fit.lower.model, &PamLinear::LOWER);
        assert!(eu < 0.01 && el < 0.01, "upper {eu}, lower {el}: {fit:?}");
    }

    #[test]
    fn papers_budget_is_reported() {
        // Paper B's 50 × 20 with W = 0.9, C₁ = C₂ = 2: printed, not asserted beyond
        // improving on the initial swarm.
        let data = single_model();
        for seed in 0..3 {
            let s = IdentifySettings {
                pso: PsoSettings {
                    seed,
                    ..PsoSettings::default()
                },
                ..IdentifySettings::default()
            };
            let fit = identify_single::<50, 4>(&data.recording(), &s).unwrap();
            let err = rel_err(&fit.model, &PamLinear::SINGLE);
            std::println!(
                "paper budget 50x20, seed {seed}: {:?}, fitness {:.4}, max relative error {:.1} %",
                fit.model.to_array(),
                fit.result.fitness,
                100.0 * err
            );
            assert!(fit.result.evaluations == 1000 && fit.result.fitness.is_finite());
        }
    }

    #[test]
    fn bad_recordings_are_rejected() {
        let l = [1.0, 2.0];
        let v = [1.0];
        let rec = Recording {
            dt: 0.01,
            muscles: [MuscleRecord::new(&l, &v)],
        };
        assert!(matches!(
            rec.validate(),
            Err(AdaptError::LengthMismatch { .. })
        ));
        let v2 = [1.0, f64::NAN];
        let rec = Recording {
            dt: 0.01,
            muscles: [MuscleRecord::new(&l, &v2)],
        };
        assert_eq!(
            identify_single::<5, 1>(&rec, &IdentifySettings::default()).unwrap_err(),
            AdaptError::NonFinite
        );
    }

    #[cfg(feature = "parallel")]
    #[test]
    fn side_by_side_fitness_equals_each_muscle_alone_to_the_bit() {
        let data = dual_model();
        let rec = data.recording();
        let models = [[40.0, 9.0, 0.8], [55.0, 4.0, 1.1], [20.0, 12.0, 0.5]];
        for p in &models {
            let d = Discrete2::new(&PamLinear::from_array(*p), rec.dt);
            let alone: f64 = rec.muscles.iter().map(|m| d.rmse(m)).sum();
            assert_eq!(fitness(p, &rec).to_bits(), alone.to_bits());
            let pair = Discrete2::rmse_sums(&[d, d], &data.upper().muscles);
            let alone: f64 = data.upper().muscles.iter().map(|m| d.rmse(m)).sum();
            assert_eq!(pair.map(f64::to_bits), [alone.to_bits(); 2]);
        }
        // Chunks of 7 (four, two, one side by side), 4, 3 (two, one) and 2, on two and
        // on four muscles, against the plain recursion of each muscle alone.
        let seven: [[f64; 3]; 7] = core::array::from_fn(|i| {
            [20.0 + 6.0 * i as f64, 12.0 - i as f64, 0.5 + 0.1 * i as f64]
        });
        let alone = |p: &[f64; 3], muscles: &[MuscleRecord]| -> f64 {
            let d = Discrete2::new(&PamLinear::from_array(*p), rec.dt);
            muscles.iter().map(|m| d.rmse(m)).sum()
        };
        for len in [7, 4, 3, 2] {
            let mut out = [0.0; 7];
            fitness_chunk(&seven[..len], &data.lower(), &mut out[..len]);
            for (p, f) in seven[..len].iter().zip(out) {
                assert_eq!(f.to_bits(), alone(p, &data.lower().muscles).to_bits());
            }
            fitness_chunk(&seven[..len], &rec, &mut out[..len]);
            for (p, f) in seven[..len].iter().zip(out) {
                assert_eq!(f.to_bits(), alone(p, &rec.muscles).to_bits());
            }
        }
        // Muscles of different lengths fall back to one at a time.
        let short = MuscleRecord::new(&data.length[0][..100], &data.voltage[0][..100]);
        let mixed = Recording {
            dt: rec.dt,
            muscles: [short, rec.muscles[1]],
        };
        let d = Discrete2::new(&PamLinear::from_array(models[0]), rec.dt);
        let alone = d.rmse(&short) + d.rmse(&rec.muscles[1]);
        assert_eq!(fitness(&models[0], &mixed).to_bits(), alone.to_bits());
    }

    #[test]
    fn parallel_identification_is_bit_identical() {
        let data = dual_model();
        let s = IdentifySettings::default();
        let a = identify_dual::<50>(&data.upper(), &data.lower(), &s).unwrap();
        let b = identify_dual_parallel::<50>(&data.upper(), &data.lower(), &s).unwrap();
        assert_eq!(a, b);
        let a = identify_single::<50, 4>(&data.recording(), &s).unwrap();
        let b = identify_single_parallel::<50, 4>(&data.recording(), &s).unwrap();
        assert_eq!(a, b);
    }
}
