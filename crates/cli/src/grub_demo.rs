//! The built-in default run: the Grub with paper A's 3 lb tip mass following a step
//! sequence under a PID on the chamber pressure difference.

use crate::log::{LogError, McapLog};
use crate::metrics::{step_metrics, StepMetrics};
use crate::reference::StepSequence;
use crate::runner::{run, LoopTiming};
use nalgebra::{Vector1, Vector2, Vector4};
use softctl_adapt::pid::{AntiWindup, IsaGains, Pid, PidSettings};
use softctl_plant::grub::Grub;
use softctl_plant::noise::SensorNoise;
use softctl_plant::units::{deg_to_rad, PA_PER_PSI};
use std::path::{Path, PathBuf};

/// The result of [`run_grub_pid`].
#[derive(Clone, Debug)]
pub struct GrubRun {
    /// Tick times, s.
    pub t: Vec<f64>,
    /// Goal angle at each tick, rad.
    pub q_goal: Vec<f64>,
    /// True angle at each tick, rad.
    pub q: Vec<f64>,
    /// True state `[q̇, q, p⁺, p⁻]` at each tick.
    pub x: Vec<[f64; 4]>,
    /// Measured (noisy) angle at each tick, rad.
    pub y: Vec<f64>,
    /// Commanded pressures at each tick, Pa.
    pub u: Vec<[f64; 2]>,
    /// Paper A's metrics (angles in rad, times in s).
    pub metrics: StepMetrics,
}

impl GrubRun {
    /// Writes the run as an MCAP log: `/grub/state`, `/grub/measurement`,
    /// `/grub/reference` and `/grub/input`, one message per control tick.
    pub fn write_mcap(&self, path: impl AsRef<Path>) -> Result<PathBuf, LogError> {
        let mut log = McapLog::create(path)?;
        let state = log.channel(
            "/grub/state",
            "softctl.GrubState",
            &[
                ("qd_rad_s", "joint velocity, rad/s"),
                ("q_rad", "joint angle, rad (0 = upright)"),
                ("p_plus_pa", "+ chamber pressure, Pa gauge"),
                ("p_minus_pa", "− chamber pressure, Pa gauge"),
            ],
        )?;
        let meas = log.channel(
            "/grub/measurement",
            "softctl.JointMeasurement",
            &[("q_rad", "measured angle, rad")],
        )?;
        let reference = log.channel(
            "/grub/reference",
            "softctl.JointGoal",
            &[("q_goal_rad", "goal angle, rad")],
        )?;
        let input = log.channel(
            "/grub/input",
            "softctl.ChamberCommand",
            &[
                ("p_plus_des_pa", "commanded + pressure, Pa gauge"),
                ("p_minus_des_pa", "commanded − pressure, Pa gauge"),
            ],
        )?;
        for k in 0..self.t.len() {
            let t = self.t[k];
            log.write(state, t, &self.x[k])?;
            log.write(meas, t, &[self.y[k]])?;
            log.write(reference, t, &[self.q_goal[k]])?;
            log.write(input, t, &self.u[k])?;
        }
        log.finish()
    }
}

/// Mean chamber pressure around which the pressure difference acts, Pa (assumed:
/// half the 0–20 psig range, so either chamber can take the whole difference).
pub const BASE_PRESSURE: f64 = 10.0 * PA_PER_PSI;

/// The step goals, deg, each held 10 s (assumed: the paper's Fig. 5 shows steps of
/// this size on this time scale; exact values are not printed).
pub const GOALS_DEG: [f64; 6] = [0.0, 20.0, -20.0, 10.0, -10.0, 0.0];

/// Runs the Grub (3 lb) under a PID on `p⁺_des − p⁻_des` at 100 Hz with 1 kHz RK4 and
/// 0.1° encoder noise (seed `seed`).
pub fn run_grub_pid(seed: u64) -> GrubRun {
    let grub = Grub::default();
    let goals = StepSequence {
        values: GOALS_DEG.iter().map(|d| deg_to_rad(*d)).collect(),
        hold: 10.0,
    };
    let timing = LoopTiming {
        dt_control: 0.01,
        substeps: 10,
        duration: goals.duration(),
    };
    // Gains in Pa of pressure difference per rad (assumed, tuned by hand on this model:
    // the loop must beat the loaded link's ≈1.9 N·m/rad net negative stiffness, and
    // K_c ≥ 40 psi/rad with the 0.28 s pressure lag goes unstable).
    let max_diff = 2.0 * BASE_PRESSURE;
    let mut pid = Pid::new(PidSettings {
        gains: IsaGains {
            kc: 25.0 * PA_PER_PSI,
            ti: 4.0,
            td: 0.3,
        },
        dt: timing.dt_control,
        output_min: -max_diff,
        output_max: max_diff,
        derivative_on_measurement: true,
        anti_windup: AntiWindup::BackCalculation {
            tracking_time: None,
        },
        ..PidSettings::default()
    })
    .expect("the demo's PID settings are valid");
    let x0 = Vector4::new(0.0, 0.0, BASE_PRESSURE, BASE_PRESSURE);
    let mut noise = SensorNoise::new(Vector1::new(deg_to_rad(0.1)), seed);
    let mut out = GrubRun {
        t: Vec::new(),
        q_goal: Vec::new(),
        q: Vec::new(),
        x: Vec::new(),
        y: Vec::new(),
        u: Vec::new(),
        metrics: step_metrics(&[], &[], 1.0),
    };
    run(
        &grub,
        x0,
        timing,
        &mut noise,
        |t, y| {
            let diff = pid.step(goals.at(t), y[0]).u;
            Vector2::new(BASE_PRESSURE + diff / 2.0, BASE_PRESSURE - diff / 2.0)
        },
        |tick| {
            out.t.push(tick.t);
            out.q_goal.push(goals.at(tick.t));
            out.q.push(tick.x[1]);
            out.x.push([tick.x[0], tick.x[1], tick.x[2], tick.x[3]]);
            out.y.push(tick.y[0]);
            out.u.push([tick.u[0], tick.u[1]]);
        },
    );
    out.metrics = step_metrics(&out.q_goal, &out.q, timing.dt_control);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pid_holds_the_loaded_grub_on_its_steps() {
        let r = run_grub_pid(1);
        assert_eq!(r.metrics.steps, GOALS_DEG.len());
        // Settles within half a degree of each goal and rises within a second.
        assert!(r.metrics.goal_error < deg_to_rad(0.5), "{:?}", r.metrics);
        assert!(r.metrics.rise_time < 1.0, "{:?}", r.metrics);
        // The commands stay inside the valve range.
        assert!(r
            .u
            .iter()
            .flatten()
            .all(|p| (0.0..=20.0 * PA_PER_PSI + 1e-9).contains(p)));
    }
}
