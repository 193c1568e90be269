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

// ---------------------------------------------------------------------------------
// The papers' metrics of a run, from what its sink saw
// ---------------------------------------------------------------------------------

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

/// Paper A's metrics from what the sink saw: `rms_error_rad`, `goal_error_rad`,
/// `rise_time_s`, `steps`, `solver_failures`, and with the RLS estimate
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
/// `link2.rise_time_s`, `link2.steps`, … `link4.…`), `solver_failures` (ticks) and
/// `joint_solver_failures` (joint solves).
pub fn king_louie(memory: &Memory, dt: f64, start: f64, failures: usize) -> Metrics {
    let from = memory
        .t()
        .iter()
        .position(|t| *t >= start - 1e-9)
        .unwrap_or(0);
    let mut out = Metrics::default();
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
    }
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
pub fn carr(memory: &Memory, start: f64, failures: usize) -> Metrics {
    let k0 = memory
        .t()
        .iter()
        .position(|t| *t >= start - 1e-9)
        .unwrap_or(memory.len());
    let mut out = Metrics::default();
    let axes = ["x", "y"];
    let mut rows = Vec::new();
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
    out.push("solver_failures", failures as f64);
    out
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
    fn rms_peak_and_overshoot() {
        let s = [0.0, 1.0, 0.0, -1.0];
        let y = [0.0, 1.2, 0.1, -0.9];
        assert!((rms_error(&s, &y) - ((0.04 + 0.01 + 0.01) / 4.0f64).sqrt()).abs() < 1e-12);
        assert!((peak_error(&s, &y) - 0.2).abs() < 1e-12);
        assert!((overshoot_percent(&s, &y).unwrap() - 20.0).abs() < 1e-9);
        assert_eq!(overshoot_percent(&[0.0; 4], &y), None);
    }
}
