//! Tracking metrics of the two papers.
//!
//! Paper A (Tables I, II), over a trial of step commands:
//! - **RMS error** `√(mean (q_goal − q)²)`;
//! - **q_goal error** `|q_goal − q|` at the end of each step, immediately before the
//!   next step command (or the trial's end), averaged over the steps;
//! - **95 % rise time**: from a step command until `q` first reaches 95 % of the way
//!   from its value at the command to its *final* value (the value just before the next
//!   step), averaged over the steps.
//!
//! Paper B (Table 4), per axis: RMSE, peak error `max |s − y|` and percentage overshoot
//! `100 (max y − max s) / max s` (undefined for an axis held at 0).
//!
//! [`grub`], [`king_louie`] and [`carr`] compute a run's metrics from its
//! [`Memory`] sink, so a log read back gives the same figures.
//!
//! All functions take samples at a fixed rate; angles in whatever unit the caller
//! passes (the printed tables use degrees for paper A).

/// Root mean square of `reference − measured`. `NaN` for empty input.
pub fn rms_error(reference: &[f64], measured: &[f64]) -> f64 {
    let n = reference.len().min(measured.len());
    if n == 0 {
        return f64::NAN;
    }
    let s: f64 = reference
        .iter()
        .zip(measured)
        .map(|(r, y)| (r - y) * (r - y))
        .sum();
    (s / n as f64).sqrt()
}

/// Maximum `|reference − measured|`.
pub fn peak_error(reference: &[f64], measured: &[f64]) -> f64 {
    reference
        .iter()
        .zip(measured)
        .map(|(r, y)| (r - y).abs())
        .fold(0.0, f64::max)
}

/// Percentage overshoot `100 (max y − max s) / max s`; `None` when `max s` is zero
/// (an axis held at 0), where the paper prints N/A.
pub fn overshoot_percent(reference: &[f64], measured: &[f64]) -> Option<f64> {
    let max_s = reference.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let max_y = measured.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    if max_s.abs() < 1e-12 || !max_s.is_finite() {
        return None;
    }
    Some(100.0 * (max_y - max_s) / max_s)
}

/// Paper A's step metrics of one joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepMetrics {
    /// RMS of `q_goal − q` over the whole trial.
    pub rms: f64,
    /// Mean `|q_goal − q|` at the end of each step.
    pub goal_error: f64,
    /// Mean 95 % rise time, s, over the steps that move (`NaN` if none do).
    pub rise_time: f64,
    /// Number of steps found.
    pub steps: usize,
}

/// Paper A's metrics for samples `q` of a joint tracking `q_goal`, both sampled every
/// `dt` seconds. A step starts at every sample where `q_goal` changes (and at the
/// first sample). Steps whose final value equals the starting value to 1e-9 have no
/// rise and are left out of the rise-time mean.
pub fn step_metrics(q_goal: &[f64], q: &[f64], dt: f64) -> StepMetrics {
    let n = q_goal.len().min(q.len());
    let mut starts = vec![0usize];
    for k in 1..n {
        if q_goal[k] != q_goal[k - 1] {
            starts.push(k);
        }
    }
    let mut goal_errors = Vec::new();
    let mut rises = Vec::new();
    for (s, &start) in starts.iter().enumerate() {
        let end = starts.get(s + 1).copied().unwrap_or(n); // exclusive
        if end <= start {
            continue;
        }
        let last = end - 1;
        goal_errors.push((q_goal[last] - q[last]).abs());
        let (q0, qf) = (q[start], q[last]);
        if (qf - q0).abs() <= 1e-9 {
            continue;
        }
        let target = q0 + 0.95 * (qf - q0);
        let up = qf > q0;
        if let Some(k) = (start..end).find(|&k| if up { q[k] >= target } else { q[k] <= target }) {
            rises.push((k - start) as f64 * dt);
        }
    }
    let mean = |v: &[f64]| {
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    StepMetrics {
        rms: rms_error(&q_goal[..n], &q[..n]),
        goal_error: mean(&goal_errors),
        rise_time: mean(&rises),
        steps: goal_errors.len(),
    }
}

/// Smallest oscillation amplitude flagged, rad: ±2° (assumed: twenty times the
/// simulated sensors' noise. The unstable inverted Grub wanders by up to ±0.7° under
/// nominal MPC from that noise alone, which is not a limit cycle; the limit cycles
/// seen on these robots are ±10° and more).
pub const OSCILLATION_THRESHOLD: f64 = 2.0 * core::f64::consts::PI / 180.0;

/// The amplitude of a sustained oscillation of the tracking error `goal − y` (rad),
/// or 0 if there is none.
///
/// The run is cut into windows: each step's hold for a piecewise-constant goal, 10 s
/// otherwise. In the second half of each window (at most its last 5 s, so that a
/// step's transient is left out) the error's deviation from its own mean counts as an
/// oscillation when it crosses zero, with hysteresis at half its amplitude, at least 4
/// times (two full periods) and at least three times as often as a sine goal of
/// `goal_frequency` Hz would make it. The largest such amplitude (half the peak to
/// peak) over the windows is returned.
pub fn oscillation_amplitude(dt: f64, goal: &[f64], y: &[f64], goal_frequency: f64) -> f64 {
    let n = goal.len().min(y.len());
    if n < 4 {
        return 0.0;
    }
    let mut bounds = vec![0usize];
    let changes = (1..n).filter(|&k| goal[k] != goal[k - 1]).count();
    if changes * 100 < n {
        bounds.extend((1..n).filter(|&k| goal[k] != goal[k - 1]));
    } else {
        let w = ((10.0 / dt).round() as usize).max(4);
        bounds.extend((1..n).filter(|k| k % w == 0));
    }
    bounds.push(n);
    let mut worst: f64 = 0.0;
    for w in bounds.windows(2) {
        let (start, end) = (w[0], w[1]);
        let len = end - start;
        let tail = (len / 2).min((5.0 / dt).round() as usize);
        if tail < 4 {
            continue;
        }
        let e: Vec<f64> = (end - tail..end).map(|k| goal[k] - y[k]).collect();
        worst = worst.max(window_amplitude(e.iter(), dt, goal_frequency));
    }
    worst
}

/// The oscillation amplitude of one window's tail `e` of the tracking error (see
/// [`oscillation_amplitude`]), or 0 if it is not one: the error's deviation from its
/// mean crosses zero, with hysteresis at half its amplitude, at least 4 times and at
/// least three times as often as a sine goal of `goal_frequency` Hz would make it.
fn window_amplitude<'a>(
    e: impl Iterator<Item = &'a f64> + Clone,
    dt: f64,
    goal_frequency: f64,
) -> f64 {
    let mut n = 0usize;
    let mut sum = 0.0;
    for v in e.clone() {
        if !v.is_finite() {
            return 0.0;
        }
        sum += v;
        n += 1;
    }
    let mean = sum / n as f64;
    let (lo, hi) = e
        .clone()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v - mean), hi.max(v - mean))
        });
    let amplitude = (hi - lo) / 2.0;
    let band = amplitude / 2.0;
    let mut side = 0i8;
    let mut crossings = 0usize;
    for v in e {
        let d = v - mean;
        let s = if d > band {
            1
        } else if d < -band {
            -1
        } else {
            0
        };
        if s != 0 && s != side {
            if side != 0 {
                crossings += 1;
            }
            side = s;
        }
    }
    let from_goal = 2.0 * goal_frequency * n as f64 * dt;
    if crossings >= 4 && crossings as f64 >= 3.0 * from_goal {
        amplitude
    } else {
        0.0
    }
}

// ---------------------------------------------------------------------------------
// The papers' metrics of a run, from what its sink saw
// ---------------------------------------------------------------------------------

/// What a run's metrics need beyond its ticks; a log carries them in its metadata, so
/// `softctl review` recomputes the run's figures from the log alone.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MetricsInputs {
    /// Controller sample time, s.
    pub dt: f64,
    /// Metrics from this time on, s.
    pub start: f64,
    /// Frequency of a sine goal, Hz (0 for steps).
    pub goal_frequency: f64,
    /// The truth's inertia, kg·m² (the Grub's RLS figures; NaN otherwise).
    pub true_inertia: f64,
}

impl MetricsInputs {
    /// As metadata entries.
    pub fn to_metadata(&self) -> Vec<(String, String)> {
        vec![
            ("dt_control_s".into(), format!("{:?}", self.dt)),
            ("metrics_start_s".into(), format!("{:?}", self.start)),
            (
                "goal_frequency_hz".into(),
                format!("{:?}", self.goal_frequency),
            ),
            (
                "true_inertia_kg_m2".into(),
                format!("{:?}", self.true_inertia),
            ),
        ]
    }

    /// From metadata entries; `None` if one is missing or not a number.
    pub fn from_metadata(m: &std::collections::BTreeMap<String, String>) -> Option<Self> {
        let get = |k: &str| m.get(k)?.parse::<f64>().ok();
        Some(MetricsInputs {
            dt: get("dt_control_s")?,
            start: get("metrics_start_s")?,
            goal_frequency: get("goal_frequency_hz")?,
            true_inertia: get("true_inertia_kg_m2")?,
        })
    }
}

/// Ticks whose controller status says a solve was not optimal (or, for King Louie, a
/// joint's solve or a sensor sample failed).
pub fn solver_failures(memory: &Memory) -> usize {
    if let Some(ok) = memory.column(engine::CONTROLLER, "solver_optimal") {
        return ok.iter().filter(|v| **v != 1.0).count();
    }
    memory
        .column(engine::CONTROLLER, "solver_failures_count")
        .map_or(0, |f| f.iter().filter(|v| **v != 0.0).count())
}

/// The papers' metrics of a run of `robot` from what its sink saw.
pub fn of_run(
    robot: crate::scenario::RobotKind,
    memory: &Memory,
    inputs: &MetricsInputs,
) -> Metrics {
    let mut online = OnlineMetrics::new(robot, inputs);
    // An in-memory accumulator: nothing to fail.
    let _ = memory.replay(&mut online);
    online.finish()
}

/// [`of_run`] computed on whole columns ([`grub`], [`king_louie`], [`carr`]): the
/// reference the online [`OnlineMetrics`] is tested against.
pub fn of_run_batch(
    robot: crate::scenario::RobotKind,
    memory: &Memory,
    inputs: &MetricsInputs,
) -> Metrics {
    use crate::scenario::RobotKind;
    let failures = solver_failures(memory);
    match robot {
        RobotKind::Grub => grub(
            memory,
            inputs.dt,
            inputs.start,
            failures,
            inputs.true_inertia,
        ),
        RobotKind::KingLouie => king_louie(
            memory,
            inputs.dt,
            inputs.start,
            failures,
            inputs.goal_frequency,
        ),
        RobotKind::Carr => carr(memory, inputs.start, failures, inputs.goal_frequency),
    }
}

use crate::engine::{self, Memory};
use softctl_adapt::stacks::king_louie::LINKS;

/// A run's metrics: named numbers in a fixed order (angles in rad, times in s).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Metrics(pub Vec<(String, f64)>);

impl Metrics {
    /// The value named `name`.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }

    /// Appends `name = value`.
    pub fn push(&mut self, name: impl Into<String>, value: f64) {
        self.0.push((name.into(), value));
    }
}

/// The largest `|q|`, rad (NaN if any sample is NaN: a run that lost its state is not
/// inside any range).
pub fn peak_angle(q: &[f64]) -> f64 {
    q.iter()
        .try_fold(0.0_f64, |m, v| (!v.is_nan()).then(|| m.max(v.abs())))
        .unwrap_or(f64::NAN)
}

/// Paper A's metrics from what the sink saw: `rms_error_rad`, `goal_error_rad`,
/// `rise_time_s`, `steps`, `oscillation_rad`, `peak_angle_rad` (the largest `|q|`),
/// `solver_failures`, and with the RLS estimate
/// `inertia_estimate_kg_m2` (at the end), `inertia_truth_kg_m2` and
/// `inertia_settling_s` (±5 % from the first step on; NaN if never).
pub fn grub(memory: &Memory, dt: f64, start: f64, failures: usize, true_inertia: f64) -> Metrics {
    let from = memory
        .t()
        .iter()
        .position(|t| *t >= start - 1e-9)
        .unwrap_or(0);
    let goal = memory
        .column(engine::REFERENCE, "q_goal_rad")
        .unwrap_or_default();
    let q = memory.column(engine::STATE, "q_rad").unwrap_or_default();
    let m = step_metrics(&goal[from.min(goal.len())..], &q[from.min(q.len())..], dt);
    let mut out = Metrics::default();
    out.push("rms_error_rad", m.rms);
    out.push("goal_error_rad", m.goal_error);
    out.push("rise_time_s", m.rise_time);
    out.push("steps", m.steps as f64);
    let osc = oscillation_amplitude(
        dt,
        &goal[from.min(goal.len())..],
        &q[from.min(q.len())..],
        0.0,
    );
    out.push("oscillation_rad", osc);
    out.push("peak_angle_rad", peak_angle(&q[from.min(q.len())..]));
    out.push(
        "oscillating",
        f64::from(u8::from(osc > OSCILLATION_THRESHOLD)),
    );
    out.push("solver_failures", failures as f64);
    let estimate = memory
        .column(engine::CONTROLLER, "inertia_estimate_kg_m2")
        .unwrap_or_default();
    if estimate.last().is_some_and(|e| e.is_finite()) {
        out.push("inertia_estimate_kg_m2", *estimate.last().unwrap());
        out.push("inertia_truth_kg_m2", true_inertia);
        out.push(
            "inertia_settling_s",
            settling_time(memory.t(), &goal, &estimate, true_inertia, 0.05).unwrap_or(f64::NAN),
        );
    }
    out
}

/// Seconds after the first step command until `estimate` stays within `band` (0.05 =
/// ±5 %) of `truth` for the rest of the run (paper A: 0.4 s for ±5 %).
pub fn settling_time(
    t: &[f64],
    goal: &[f64],
    estimate: &[f64],
    truth: f64,
    band: f64,
) -> Option<f64> {
    let first_step = (1..goal.len()).find(|&k| goal[k] != goal[k - 1])?;
    let outside = |k: usize| {
        let e = estimate[k];
        !(e.is_finite() && (e - truth).abs() <= band * truth)
    };
    if outside(t.len() - 1) {
        return None;
    }
    let last_out = (first_step..t.len()).rev().find(|&k| outside(k));
    let settled = last_out.map_or(first_step, |k| k + 1);
    Some(t[settled] - t[first_step])
}
/// Paper A's metrics of links 2–4 (`link2.rms_error_rad`, `link2.goal_error_rad`,
/// `link2.rise_time_s`, `link2.steps`, `link2.oscillation_rad`, `link2.peak_angle_rad`,
/// … `link4.…`), `solver_failures` (ticks) and
/// `joint_solver_failures` (joint solves).
pub fn king_louie(
    memory: &Memory,
    dt: f64,
    start: f64,
    failures: usize,
    goal_frequency: f64,
) -> Metrics {
    let from = memory
        .t()
        .iter()
        .position(|t| *t >= start - 1e-9)
        .unwrap_or(0);
    let mut out = Metrics::default();
    let mut worst: f64 = 0.0;
    for &j in LINKS.iter() {
        let n = j + 1;
        let goal = memory
            .column(engine::REFERENCE, &format!("q_goal{n}_rad"))
            .unwrap_or_default();
        let q = memory
            .column(engine::STATE, &format!("q{n}_rad"))
            .unwrap_or_default();
        let k = from.min(goal.len());
        let m = step_metrics(&goal[k..], &q[k..], dt);
        out.push(format!("link{n}.rms_error_rad"), m.rms);
        out.push(format!("link{n}.goal_error_rad"), m.goal_error);
        out.push(format!("link{n}.rise_time_s"), m.rise_time);
        out.push(format!("link{n}.steps"), m.steps as f64);
        let osc = oscillation_amplitude(dt, &goal[k..], &q[k..], goal_frequency);
        out.push(format!("link{n}.oscillation_rad"), osc);
        out.push(format!("link{n}.peak_angle_rad"), peak_angle(&q[k..]));
        worst = worst.max(osc);
    }
    out.push(
        "oscillating",
        f64::from(u8::from(worst > OSCILLATION_THRESHOLD)),
    );
    out.push("solver_failures", failures as f64);
    let joint: f64 = memory
        .column(engine::CONTROLLER, "solver_failures_count")
        .unwrap_or_default()
        .iter()
        .sum();
    out.push("joint_solver_failures", joint);
    out
}
/// Table 4's metrics per axis over the ticks from `start` s on, on the measured
/// angles: `rmse_x_rad`, `rmse_y_rad`, `peak_x_rad`, `peak_y_rad`, `overshoot_x_pct`,
/// `overshoot_y_pct` (NaN: N/A, an axis held at 0), and `solver_failures`.
pub fn carr(memory: &Memory, start: f64, failures: usize, goal_frequency: f64) -> Metrics {
    let k0 = memory
        .t()
        .iter()
        .position(|t| *t >= start - 1e-9)
        .unwrap_or(memory.len());
    let mut out = Metrics::default();
    let axes = ["x", "y"];
    let mut rows = Vec::new();
    let mut oscillations = Vec::new();
    for a in axes {
        let field = format!("theta_{a}_rad");
        let s = memory.column(engine::REFERENCE, &field).unwrap_or_default();
        let y = memory
            .column(engine::MEASUREMENT, &field)
            .unwrap_or_default();
        let k = k0.min(s.len());
        rows.push((
            rms_error(&s[k..], &y[k..]),
            peak_error(&s[k..], &y[k..]),
            overshoot_percent(&s[k..], &y[k..]).unwrap_or(f64::NAN),
        ));
        let t = memory.t();
        let dt = if t.len() > 1 { t[1] - t[0] } else { 1.0 };
        oscillations.push(oscillation_amplitude(dt, &s[k..], &y[k..], goal_frequency));
    }
    for (a, r) in axes.iter().zip(&rows) {
        out.push(format!("rmse_{a}_rad"), r.0);
    }
    for (a, r) in axes.iter().zip(&rows) {
        out.push(format!("peak_{a}_rad"), r.1);
    }
    for (a, r) in axes.iter().zip(&rows) {
        out.push(format!("overshoot_{a}_pct"), r.2);
    }
    for (a, o) in axes.iter().zip(&oscillations) {
        out.push(format!("oscillation_{a}_rad"), *o);
    }
    let worst = oscillations.iter().copied().fold(0.0, f64::max);
    out.push(
        "oscillating",
        f64::from(u8::from(worst > OSCILLATION_THRESHOLD)),
    );
    out.push("solver_failures", failures as f64);
    out
}

// ---------------------------------------------------------------------------------
// The same metrics while the run goes, in bounded memory
// ---------------------------------------------------------------------------------

/// [`step_metrics`] one sample at a time, to the bit. It keeps the sums, the current
/// step's first and last samples and the step's running-maximum and running-minimum
/// records (each sample that beats every earlier one): the first sample to reach any
/// level is one of them, so the rise time of the finished step is exact. Memory is the
/// number of records, a few hundred for a settling step, not the run's length.
#[derive(Clone, Debug)]
pub struct StepAccumulator {
    dt: f64,
    n: usize,
    sum_sq: f64,
    start: usize,
    q0: f64,
    last: Option<(f64, f64)>,
    highs: Vec<(usize, f64)>,
    lows: Vec<(usize, f64)>,
    goal_errors: (f64, usize),
    rises: (f64, usize),
}

impl StepAccumulator {
    /// An accumulator for samples every `dt` s.
    pub fn new(dt: f64) -> Self {
        StepAccumulator {
            dt,
            n: 0,
            sum_sq: 0.0,
            start: 0,
            q0: f64::NAN,
            last: None,
            highs: Vec::new(),
            lows: Vec::new(),
            goal_errors: (0.0, 0),
            rises: (0.0, 0),
        }
    }

    /// The next sample: goal and angle.
    pub fn push(&mut self, goal: f64, q: f64) {
        let k = self.n;
        match self.last {
            None => self.begin(0, q),
            Some((previous, _)) if goal != previous => {
                self.close();
                self.begin(k, q);
            }
            Some(_) => {}
        }
        if !q.is_nan() {
            if self.highs.last().is_none_or(|&(_, m)| q > m) {
                self.highs.push((k, q));
            }
            if self.lows.last().is_none_or(|&(_, m)| q < m) {
                self.lows.push((k, q));
            }
        }
        self.sum_sq += (goal - q) * (goal - q);
        self.last = Some((goal, q));
        self.n += 1;
    }

    fn begin(&mut self, k: usize, q: f64) {
        self.start = k;
        self.q0 = q;
        self.highs.clear();
        self.lows.clear();
    }

    /// Ends the current step at the last sample pushed.
    fn close(&mut self) {
        let Some((goal, qf)) = self.last else {
            return;
        };
        self.goal_errors.0 += (goal - qf).abs();
        self.goal_errors.1 += 1;
        let q0 = self.q0;
        if (qf - q0).abs() <= 1e-9 {
            return;
        }
        let target = q0 + 0.95 * (qf - q0);
        let first = if qf > q0 {
            self.highs.iter().find(|&&(_, v)| v >= target)
        } else {
            self.lows.iter().find(|&&(_, v)| v <= target)
        };
        if let Some(&(k, _)) = first {
            self.rises.0 += (k - self.start) as f64 * self.dt;
            self.rises.1 += 1;
        }
    }

    /// The metrics of the samples so far.
    pub fn finish(&self) -> StepMetrics {
        let mut done = self.clone();
        done.close();
        let mean = |(sum, n): (f64, usize)| if n == 0 { f64::NAN } else { sum / n as f64 };
        StepMetrics {
            rms: if done.n == 0 {
                f64::NAN
            } else {
                (done.sum_sq / done.n as f64).sqrt()
            },
            goal_error: mean(done.goal_errors),
            rise_time: mean(done.rises),
            steps: done.goal_errors.1,
        }
    }
}

/// [`oscillation_amplitude`] one sample at a time, to the bit: both of its windowings
/// (each step's hold, and 10 s windows) are evaluated as the windows close, from a
/// ring of the last 5 s of the error, and the one the whole run calls for (a
/// piecewise-constant goal or not) is picked at the end.
#[derive(Clone, Debug)]
pub struct OscillationAccumulator {
    dt: f64,
    goal_frequency: f64,
    tail_max: usize,
    window: usize,
    n: usize,
    changes: usize,
    previous_goal: f64,
    ring: std::collections::VecDeque<f64>,
    step_start: usize,
    fixed_start: usize,
    worst_steps: f64,
    worst_fixed: f64,
}

impl OscillationAccumulator {
    /// An accumulator for samples every `dt` s tracking a goal of `goal_frequency` Hz.
    pub fn new(dt: f64, goal_frequency: f64) -> Self {
        let tail_max = (5.0 / dt).round() as usize;
        OscillationAccumulator {
            dt,
            goal_frequency,
            tail_max,
            window: ((10.0 / dt).round() as usize).max(4),
            n: 0,
            changes: 0,
            previous_goal: f64::NAN,
            ring: std::collections::VecDeque::with_capacity(tail_max),
            step_start: 0,
            fixed_start: 0,
            worst_steps: 0.0,
            worst_fixed: 0.0,
        }
    }

    /// The next sample: goal and output.
    pub fn push(&mut self, goal: f64, y: f64) {
        let k = self.n;
        if k > 0 {
            if goal != self.previous_goal {
                self.changes += 1;
                self.worst_steps = self.worst_steps.max(self.amplitude(self.step_start, k));
                self.step_start = k;
            }
            if k.is_multiple_of(self.window) {
                self.worst_fixed = self.worst_fixed.max(self.amplitude(self.fixed_start, k));
                self.fixed_start = k;
            }
        }
        if self.tail_max > 0 {
            if self.ring.len() == self.tail_max {
                self.ring.pop_front();
            }
            self.ring.push_back(goal - y);
        }
        self.previous_goal = goal;
        self.n += 1;
    }

    /// The oscillation amplitude of the window `[start, end)`, which ends at the last
    /// sample pushed (0 if it does not count as one).
    fn amplitude(&self, start: usize, end: usize) -> f64 {
        let tail = ((end - start) / 2).min(self.tail_max);
        if tail < 4 {
            return 0.0;
        }
        window_amplitude(
            self.ring.range(self.ring.len() - tail..),
            self.dt,
            self.goal_frequency,
        )
    }

    /// The amplitude over the samples so far.
    pub fn finish(&self) -> f64 {
        if self.n < 4 {
            return 0.0;
        }
        if self.changes * 100 < self.n {
            self.worst_steps
                .max(self.amplitude(self.step_start, self.n))
        } else {
            self.worst_fixed
                .max(self.amplitude(self.fixed_start, self.n))
        }
    }
}

/// One tracked channel of a run: its goal and output columns and their accumulators.
#[derive(Clone, Debug)]
struct Channel {
    goal: Option<(usize, usize)>,
    y: Option<(usize, usize)>,
    steps: StepAccumulator,
    oscillation: OscillationAccumulator,
    /// Largest `|y|` (NaN once a sample was NaN).
    peak: f64,
    /// CARR's Table 4 sums: `Σ (goal − y)²`, samples, `max |goal − y|`, `max goal`,
    /// `max y`.
    table4: (f64, usize, f64, f64, f64),
}

/// A run's metrics as its ticks arrive: the [`engine::Sink`] a run feeds beside its log
/// (and, when asked to keep them, its [`Memory`]), so a long run's memory stays flat.
/// [`of_run`] replays a [`Memory`] through it, so a run, a log read back and Python all
/// give the same figures to the bit.
#[derive(Clone, Debug)]
pub struct OnlineMetrics {
    robot: crate::scenario::RobotKind,
    inputs: MetricsInputs,
    channels: Vec<Channel>,
    optimal: Option<(usize, usize)>,
    failures_count: Option<(usize, usize)>,
    estimate: Option<(usize, usize)>,
    started: bool,
    ticks: usize,
    failures: usize,
    joint_failures: f64,
    last_estimate: Option<f64>,
    previous_goal: Option<f64>,
    first_step_t: Option<f64>,
    settled_at: Option<f64>,
}

impl OnlineMetrics {
    /// Metrics of a run of `robot` with `inputs`.
    pub fn new(robot: crate::scenario::RobotKind, inputs: &MetricsInputs) -> Self {
        OnlineMetrics {
            robot,
            inputs: *inputs,
            channels: Vec::new(),
            optimal: None,
            failures_count: None,
            estimate: None,
            started: false,
            ticks: 0,
            failures: 0,
            joint_failures: 0.0,
            last_estimate: None,
            previous_goal: None,
            first_step_t: None,
            settled_at: None,
        }
    }

    /// Ticks seen.
    pub fn ticks(&self) -> usize {
        self.ticks
    }

    /// The metrics of the ticks seen so far.
    pub fn finish(&self) -> Metrics {
        use crate::scenario::RobotKind;
        let mut out = Metrics::default();
        match self.robot {
            RobotKind::Grub => {
                let c = &self.channels[0];
                let m = c.steps.finish();
                out.push("rms_error_rad", m.rms);
                out.push("goal_error_rad", m.goal_error);
                out.push("rise_time_s", m.rise_time);
                out.push("steps", m.steps as f64);
                let osc = c.oscillation.finish();
                out.push("oscillation_rad", osc);
                out.push("peak_angle_rad", c.peak);
                out.push(
                    "oscillating",
                    f64::from(u8::from(osc > OSCILLATION_THRESHOLD)),
                );
                out.push("solver_failures", self.failures as f64);
                if let Some(e) = self.last_estimate.filter(|e| e.is_finite()) {
                    out.push("inertia_estimate_kg_m2", e);
                    out.push("inertia_truth_kg_m2", self.inputs.true_inertia);
                    let settling = match (self.first_step_t, self.settled_at) {
                        (Some(first), Some(settled)) => settled - first,
                        _ => f64::NAN,
                    };
                    out.push("inertia_settling_s", settling);
                }
            }
            RobotKind::KingLouie => {
                let mut worst: f64 = 0.0;
                for (c, &j) in self.channels.iter().zip(LINKS.iter()) {
                    let n = j + 1;
                    let m = c.steps.finish();
                    out.push(format!("link{n}.rms_error_rad"), m.rms);
                    out.push(format!("link{n}.goal_error_rad"), m.goal_error);
                    out.push(format!("link{n}.rise_time_s"), m.rise_time);
                    out.push(format!("link{n}.steps"), m.steps as f64);
                    let osc = c.oscillation.finish();
                    out.push(format!("link{n}.oscillation_rad"), osc);
                    out.push(format!("link{n}.peak_angle_rad"), c.peak);
                    worst = worst.max(osc);
                }
                out.push(
                    "oscillating",
                    f64::from(u8::from(worst > OSCILLATION_THRESHOLD)),
                );
                out.push("solver_failures", self.failures as f64);
                out.push("joint_solver_failures", self.joint_failures);
            }
            RobotKind::Carr => {
                let axes = ["x", "y"];
                let table4: Vec<(f64, f64, f64)> = self
                    .channels
                    .iter()
                    .map(|c| {
                        let (sum_sq, n, peak, max_s, max_y) = c.table4;
                        let rms = if n == 0 {
                            f64::NAN
                        } else {
                            (sum_sq / n as f64).sqrt()
                        };
                        let overshoot = if max_s.abs() < 1e-12 || !max_s.is_finite() {
                            f64::NAN
                        } else {
                            100.0 * (max_y - max_s) / max_s
                        };
                        (rms, peak, overshoot)
                    })
                    .collect();
                for (a, r) in axes.iter().zip(&table4) {
                    out.push(format!("rmse_{a}_rad"), r.0);
                }
                for (a, r) in axes.iter().zip(&table4) {
                    out.push(format!("peak_{a}_rad"), r.1);
                }
                for (a, r) in axes.iter().zip(&table4) {
                    out.push(format!("overshoot_{a}_pct"), r.2);
                }
                let oscillations: Vec<f64> = self
                    .channels
                    .iter()
                    .map(|c| c.oscillation.finish())
                    .collect();
                for (a, o) in axes.iter().zip(&oscillations) {
                    out.push(format!("oscillation_{a}_rad"), *o);
                }
                let worst = oscillations.iter().copied().fold(0.0, f64::max);
                out.push(
                    "oscillating",
                    f64::from(u8::from(worst > OSCILLATION_THRESHOLD)),
                );
                out.push("solver_failures", self.failures as f64);
            }
        }
        out
    }
}

impl engine::Sink for OnlineMetrics {
    fn open(&mut self, topics: &[engine::Topic]) -> Result<(), crate::log::LogError> {
        use crate::scenario::RobotKind;
        let find = |topic: usize, field: &str| -> Option<(usize, usize)> {
            let k = topics
                .get(topic)?
                .fields
                .iter()
                .position(|(n, _)| n == field)?;
            Some((topic, k))
        };
        let names: Vec<(usize, String, usize, String)> = match self.robot {
            RobotKind::Grub => vec![(
                engine::REFERENCE,
                "q_goal_rad".into(),
                engine::STATE,
                "q_rad".into(),
            )],
            RobotKind::KingLouie => LINKS
                .iter()
                .map(|&j| {
                    let n = j + 1;
                    (
                        engine::REFERENCE,
                        format!("q_goal{n}_rad"),
                        engine::STATE,
                        format!("q{n}_rad"),
                    )
                })
                .collect(),
            RobotKind::Carr => ["x", "y"]
                .iter()
                .map(|a| {
                    let f = format!("theta_{a}_rad");
                    (engine::REFERENCE, f.clone(), engine::MEASUREMENT, f)
                })
                .collect(),
        };
        let dt = self.inputs.dt;
        self.channels = names
            .iter()
            .map(|(gt, gf, yt, yf)| Channel {
                goal: find(*gt, gf),
                y: find(*yt, yf),
                steps: StepAccumulator::new(dt),
                oscillation: OscillationAccumulator::new(dt, self.inputs.goal_frequency),
                peak: 0.0,
                table4: (0.0, 0, 0.0, f64::NEG_INFINITY, f64::NEG_INFINITY),
            })
            .collect();
        self.optimal = find(engine::CONTROLLER, "solver_optimal");
        self.failures_count = find(engine::CONTROLLER, "solver_failures_count");
        self.estimate = if self.robot == RobotKind::Grub {
            find(engine::CONTROLLER, "inertia_estimate_kg_m2")
        } else {
            None
        };
        Ok(())
    }

    fn write(&mut self, t: f64, rows: &[&[f64]]) -> Result<(), crate::log::LogError> {
        self.ticks += 1;
        let value = |at: Option<(usize, usize)>| at.map(|(topic, k)| rows[topic][k]);
        // Over the whole run: solver failures and the RLS estimate's settling.
        if let Some(ok) = value(self.optimal) {
            self.failures += usize::from(ok != 1.0);
        } else if let Some(f) = value(self.failures_count) {
            self.failures += usize::from(f != 0.0);
        }
        if self.robot == crate::scenario::RobotKind::KingLouie {
            if let Some(f) = value(self.failures_count) {
                self.joint_failures += f;
            }
        }
        if let Some(e) = value(self.estimate) {
            self.last_estimate = Some(e);
            let goal = self.channels.first().and_then(|c| value(c.goal));
            if let (Some(g), Some(previous)) = (goal, self.previous_goal) {
                if self.first_step_t.is_none() && g != previous {
                    self.first_step_t = Some(t);
                }
            }
            self.previous_goal = goal;
            if self.first_step_t.is_some() {
                let truth = self.inputs.true_inertia;
                let outside = !(e.is_finite() && (e - truth).abs() <= 0.05 * truth);
                if outside {
                    self.settled_at = None;
                } else if self.settled_at.is_none() {
                    self.settled_at = Some(t);
                }
            }
        }
        // From the metrics' start on: the tracking metrics.
        if !self.started && t >= self.inputs.start - 1e-9 {
            self.started = true;
        }
        if !self.started {
            return Ok(());
        }
        let carr = self.robot == crate::scenario::RobotKind::Carr;
        for c in self.channels.iter_mut() {
            let (Some(goal), Some(y)) = (value(c.goal), value(c.y)) else {
                continue;
            };
            c.steps.push(goal, y);
            c.oscillation.push(goal, y);
            c.peak = if c.peak.is_nan() || y.is_nan() {
                f64::NAN
            } else {
                c.peak.max(y.abs())
            };
            if carr {
                let (sum_sq, n, peak, max_s, max_y) = &mut c.table4;
                *sum_sq += (goal - y) * (goal - y);
                *n += 1;
                *peak = peak.max((goal - y).abs());
                *max_s = max_s.max(goal);
                *max_y = max_y.max(y);
            }
        }
        Ok(())
    }

    fn close(&mut self) -> Result<(), crate::log::LogError> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_order_step_response_has_the_closed_form_rise_time() {
        // q(t) = q_f (1 − e^{−t/τ}) reaches 95 % of its final value at t = −τ ln(0.05)
        // when the final value is taken at the step's end (≈ q_f for a long step).
        let (dt, tau, len) = (1e-3, 0.5, 20_000);
        let goal: Vec<f64> = (0..2 * len)
            .map(|k| if k < len { 1.0 } else { -1.0 })
            .collect();
        let mut q = Vec::with_capacity(2 * len);
        for k in 0..2 * len {
            let (t, from, to) = if k < len {
                (k as f64 * dt, 0.0, 1.0)
            } else {
                ((k - len) as f64 * dt, 1.0, -1.0)
            };
            q.push(to + (from - to) * (-t / tau).exp());
        }
        let m = step_metrics(&goal, &q, dt);
        assert_eq!(m.steps, 2);
        let exact = -tau * 0.05f64.ln();
        assert!(
            (m.rise_time - exact).abs() < 2.0 * dt,
            "{} vs {}",
            m.rise_time,
            exact
        );
        assert!(m.goal_error < 1e-6);
    }

    #[test]
    fn goal_error_is_the_offset_at_the_step_end() {
        let goal = [0.0, 0.0, 2.0, 2.0, 2.0, 5.0, 5.0];
        let q = [0.0, 0.0, 0.5, 1.5, 1.8, 2.0, 4.0];
        let m = step_metrics(&goal, &q, 0.1);
        assert_eq!(m.steps, 3);
        assert!((m.goal_error - (0.0 + 0.2 + 1.0) / 3.0).abs() < 1e-12);
        // Step 2: from 0.5 (value at the command) to 1.8: 95 % is 1.735, first reached at
        // the third sample of the step; step 3 from 2.0 to 4.0: 3.9, at its 2nd sample.
        assert!(
            (m.rise_time - (0.2 + 0.1) / 2.0).abs() < 1e-12,
            "{}",
            m.rise_time
        );
    }

    #[test]
    fn a_limit_cycle_is_flagged_and_a_settled_step_or_a_tracked_sine_is_not() {
        let dt = 0.01;
        let n = 2000;
        let goal: Vec<f64> = (0..n).map(|k| if k < n / 2 { 0.0 } else { 0.3 }).collect();
        // Settles on each step with a decaying transient: no oscillation.
        let settled: Vec<f64> = (0..n)
            .map(|k| {
                let (t0, g) = if k < n / 2 { (0, 0.0) } else { (n / 2, 0.3) };
                let t = (k - t0) as f64 * dt;
                g - g * (-2.0 * t).exp() * (3.0 * t).cos()
            })
            .collect();
        assert_eq!(oscillation_amplitude(dt, &goal, &settled, 0.0), 0.0);
        // A 0.5 Hz limit cycle of ±2° around the goal: flagged with its amplitude.
        let a = 2f64.to_radians();
        let cycling: Vec<f64> = (0..n)
            .map(|k| goal[k] + a * (std::f64::consts::PI * k as f64 * dt).sin())
            .collect();
        let amp = oscillation_amplitude(dt, &goal, &cycling, 0.0);
        assert!((amp - a).abs() < 0.02 * a, "{amp}");
        // A 0.05 Hz sine tracked with a small lag: its error is at the goal's frequency.
        let sine: Vec<f64> = (0..n)
            .map(|k| 0.2 * (0.1 * std::f64::consts::PI * k as f64 * dt).sin())
            .collect();
        let lagged: Vec<f64> = (0..n)
            .map(|k| 0.2 * (0.1 * std::f64::consts::PI * (k as f64 * dt - 0.2)).sin())
            .collect();
        assert_eq!(oscillation_amplitude(dt, &sine, &lagged, 0.05), 0.0);
    }

    #[test]
    fn rms_peak_and_overshoot() {
        let s = [0.0, 1.0, 0.0, -1.0];
        let y = [0.0, 1.2, 0.1, -0.9];
        assert!((rms_error(&s, &y) - ((0.04 + 0.01 + 0.01) / 4.0f64).sqrt()).abs() < 1e-12);
        assert!((peak_error(&s, &y) - 0.2).abs() < 1e-12);
        assert!((overshoot_percent(&s, &y).unwrap() - 20.0).abs() < 1e-9);
        assert_eq!(overshoot_percent(&[0.0; 4], &y), None);
    }
}
