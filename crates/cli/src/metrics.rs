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
