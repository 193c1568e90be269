//! Paper A's King Louie experiment: the 4-DoF inflatable arm following step or sine
//! goals on links 2–4 under Coupling-Torque MPC (Eq 6), nominal or with MRAC (Eq 7–14),
//! with a payload that can be attached and removed during the run.
//!
//! One control tick (100 Hz):
//!
//! ```text
//! sensors y = [q₁…₄, p⁺₁…₄, p⁻₁…₄] ─► x̂ = [q̇ (filtered differences), q, p⁺, p⁻]
//!   arm model at x̂ (Eq 1): M q̈ + (C + K_d) q̇ + K_p q + G = K_γ⁺ p⁺ − K_γ⁻ p⁻
//!                                                          (controller's arm: no payload)
//!   per controlled joint i (0-based 1, 2, 3 = links 2, 3, 4), the split (Eq 6):
//!     M_ii q̈_i + (C_ii + K_d) q̇_i + K_p q_i = K_γ⁺ p⁺_i − K_γ⁻ p⁻_i − τ_c,i,
//!     τ_c,i = g_i + Σ_{j≠i} C_ij q̇_j, held over the horizon  ([`CouplingSplit::QuasiStatic`])
//!     [+ b̂_i: offset-free disturbance estimate, see below]
//!     [− Ω_i from MRAC (Eq 8–11, regressor Eq 14) in the q̈ row]   (Eq 7, MRAC/MPC)
//!     exact ZOH ─► MPC over N = 150 steps of 10 ms, N_u = 10 moves (box and rate limits)
//!   joint 0 (link 1, about the vertical): constant commands, see [`HOLD_PRESSURE`]
//! ```
//!
//! # What "nominal" includes
//! Nominal CT-MPC is Eq 6 on the controller's model of the arm *without* payload, with
//! the coupling torque held over the horizon, and — when
//! [`KingLouieSetup::disturbance_gain`] is non-zero — an offset-free disturbance
//! estimate: a constant acceleration bias `b̂_i` per joint, updated every tick from the
//! last one-step prediction error of the joint angle (`b̂ ← b̂ + L e / F₂₁`, with `F` the
//! joint's `∫₀ʰ e^{As} ds` so that `F₂₁ b` is the angle a bias `b` adds in one sample),
//! and added to the q̈ row of the drift like Ω. That is the standard practitioner's
//! integral action in MPC; it is *not* paper A's nominal controller, which has none
//! (`disturbance_gain = 0`, [`KingLouieSetup::paper_nominal`]). MRAC/MPC runs without
//! it by default: Ω is the paper's offset-free mechanism.
//!
//! # Why this split, rate and horizon (assumed: measured on this model)
//! The truth arm's mechanical modes (16-state linearisation at `q = 0`) are a shoulder
//! pair at 5.5 rad/s, ζ = 0.29 with no payload and 3.1 rad/s, ζ = 0.16 with 3 lb
//! (the ≈2 s oscillation the old controller fell into), plus *overdamped* real modes
//! (−10, −11, −120, −1290 1/s; with 3 lb −10, −12, −59, −714): the distal links have
//! no resonance above the control band to resolve. The 44 and 98 rad/s "modes" of the
//! first version were those of [`CouplingSplit::Blocks`]' per-joint models, whose own
//! blocks are rows of `M⁻¹` (link 2: −M⁻¹₂₂ K_p ⇒ 16 rad/s where the arm has 5.5).
//! That split also puts `Σ_{j≠i} (M⁻¹)_ij (K_γ⁺ p⁺_j − K_γ⁻ p⁻_j − G_j …)` into the held
//! drift: terms of hundreds of rad/s² that cancel only when the model's gravity is
//! right, so with an unknown 3 lb (≈9 N·m at the shoulder) the held drift is wrong by
//! `M⁻¹`'s off-diagonals (≈50–300 kg⁻¹m⁻²) times newton-metres. [`CouplingSplit::Torque`]
//! removes the first problem (`M_ii` gives 6.2 rad/s for link 2) but keeps the second
//! through `M_ij q̈_j` with `q̈_j` from the wrong model. [`CouplingSplit::QuasiStatic`]
//! takes the other joints' accelerations as zero over the horizon (as the held drift
//! already takes their velocities as constant), so a payload error enters only as the
//! gravity torque it is. Measured (steps of [`STEP_GOALS_DEG`], seed 1, q_goal error of
//! links 2–4, deg):
//!
//! | controller, rate, split | 0 lb | 3 lb |
//! |---|---|---|
//! | paper-nominal, 20 Hz, N = 30, blocks (first version) | 0.55 0.17 0.07 | 60 21 6.6 (limit cycle) |
//! | nominal + estimate, 20 Hz, N = 30, blocks | 0.10 0.07 0.06 | 50 19 5.3 (limit cycle) |
//! | paper-nominal, 100 Hz, N = 150, blocks | 0.15 0.09 0.03 | 50 18 6.3 (limit cycle) |
//! | nominal + estimate, 100 Hz, N = 150, blocks | 0.09 0.03 0.05 | 30 14 5.5 (limit cycle) |
//! | paper-nominal, 100 Hz, torque | 0.68 0.79 0.10 | 45 14 7.7 (limit cycle) |
//! | nominal + estimate, 100 Hz, torque | 0.18 0.09 0.05 | 0.27 0.18 0.08 |
//! | **paper-nominal, 100 Hz, quasi-static** | 0.11 0.04 0.04 | 35 18 6.3 (settled sag) |
//! | **nominal + estimate, 100 Hz, quasi-static** | 0.15 0.06 0.06 | 0.58 0.24 0.11 |
//!
//! (100 Hz rows with Q = 50, R_Δ = 100 /psi²; at 20 Hz with the blocks split only
//! R_Δ ≥ 1000 /psi², 5–6 s rises, avoided the limit cycle, still 4–10° off with 3 lb.)
//! So the rate alone does not fix the payload; the split does (the quasi-static split
//! at 20 Hz, `N = 30` was not measured).
//! Paper-nominal with 3 lb is stable but sags by the unmodelled gravity torque over
//! the joint stiffness (≈9 N·m / 12.3 N·m/rad ≈ 40°): Eq 6 alone has no integral
//! action; the paper's hardware, 8.66°, had a model nearer its truth. MRAC/MPC (Eq 7,
//! Γ = 3e-5) started from θ after 300 s of no-load steps (θ_{m=0}) cuts that sag on
//! links 2 and 4 (28.6°, 3.4° against 35.4°, 6.3°) but not on link 3 (19.6° against
//! 17.6°), and costs 0.3–0.5° on links 3–4 with no payload: the offset-free estimate,
//! not Eq 14's MRAC, is what makes this stack robust to the payload.
//!
//! - 100 Hz (assumed: the public node runs at 300 Hz; 100 Hz is the slowest of the
//!   rates tried at which the estimate absorbs the 3 lb, and keeps a 300 s run at
//!   ≈3 s in release).
//! - `N = 150` (1.5 s): two time constants of the slow pressure loops of joints 1–2
//!   (α = 1.31 1/s); a horizon much shorter than that cannot see a pressure command's
//!   effect on the angle (at 100 Hz with `N = 30` the loop rang: 27° q_goal error).
//! - `N_u = 10` moves (0.1 s), then held: the QP stays 20 variables × 18 rate rows.
//!   `N_u = 5` costs 2.7× less and gives 0.87/0.44/0.18° with 3 lb.
//! - No soft joint-limit rows: at `N = 150` they would be 300 rows per joint and
//!   double the step cost; the goals stay within ±30°, the plant has its end stops,
//!   and no run here came within 60° of the ±120° limits with them on (identical
//!   results with and without).
//! - Q = 50 /rad² per step, terminal 500, R_Δ = 100 /psi² per move, rate limit
//!   0.6 psi per tick (60 psi/s, as before). R_Δ = 30 is a little faster, 1000 slower
//!   with 3 lb (2.9° on link 2).
//! - Estimate gain L = 0.3 (L = 0.1: 0.25/0.46/0.23° with 3 lb; 0.6: 1.3/0.36/0.15°).
//! - Velocity filter τ = 0.05 s (τ = 0.02: 8° on link 2 with 3 lb, from noise).

use crate::estimate::VelocityFilter;
use crate::log::{LogError, McapLog};
use crate::metrics::{step_metrics, StepMetrics};
use crate::reference::{Sine, StepSequence};
use crate::setup::invalid;
pub use crate::setup::SetupError;
use nalgebra::{SMatrix, SVector, Vector1};
use softctl_adapt::mrac::{Mrac, MracSettings, OmegaPath};
use softctl_adapt::regressor::{king_louie as kl_regressor, KING_LOUIE_LINKS, KING_LOUIE_PARAMS};
use softctl_mpc::coupling_torque::{joint_inputs, joint_model, joint_states};
use softctl_mpc::{CouplingTorqueMpc, Limits, MpcSettings, Preview, Scaling, Weights};
use softctl_plant::discretize::expm_and_integral;
use softctl_plant::king_louie::{CouplingSplit, KingLouie, INPUTS, JOINTS, STATES};
use softctl_plant::noise::SensorNoise;
use softctl_plant::units::{deg_to_rad, KG_PER_LB, PA_PER_PSI};
use softctl_plant::{simulate_hold, Measured, Plant};
use std::path::{Path, PathBuf};

/// The controlled joints, 0-based: the paper's links 2, 3 and 4.
pub const LINKS: [usize; 3] = [1, 2, 3];
/// Number of controlled links.
pub const NL: usize = 3;
/// Prediction horizon, samples (1.5 s at the default 100 Hz; see the module docs).
pub const HORIZON: usize = 150;
/// Largest control horizon, moves ([`KingLouieSetup::control_horizon`] ≤ this).
pub const CONTROL_HORIZON: usize = 10;
/// Decision capacity: 2 inputs × [`CONTROL_HORIZON`] moves (no joint-limit slack).
pub const NZ: usize = 2 * CONTROL_HORIZON;
/// Row capacity: 2 × ([`CONTROL_HORIZON`] − 1) rate rows (soft joint limits would add
/// `2 · HORIZON` = 300 rows; see the module docs for why they are off).
pub const NM: usize = 2 * (CONTROL_HORIZON - 1);
/// The Coupling-Torque MPC of this module: 3 joints, `N = 150`, `N_u ≤ 10` (sized as
/// `softctl_mpc::shapes` explains).
pub type ArmCtMpc = CouplingTorqueMpc<NL, HORIZON, NZ, NM>;
/// Eq 14's MRAC: 10 parameters for each of links 2–4.
pub type ArmMrac = Mrac<KING_LOUIE_PARAMS, KING_LOUIE_LINKS>;
/// θ of [`ArmMrac`], one column per link.
pub type Theta = SMatrix<f64, KING_LOUIE_PARAMS, KING_LOUIE_LINKS>;

/// The − chamber pressure of every joint at the start, and of joint 0 throughout, Pa
/// (assumed: 5 psig, a quarter of the range, leaves the + chamber room to lift 3 lb).
pub const HOLD_PRESSURE: f64 = 5.0 * PA_PER_PSI;

/// Paper A's maximum payload, kg (3 lb).
pub const PAPER_PAYLOAD_KG: f64 = 3.0 * KG_PER_LB;

/// Which controller drives the arm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KingLouieControl {
    /// Nominal Coupling-Torque MPC (Eq 6; MRAC off).
    Nominal,
    /// MRAC/MPC: Ω from Eq 8–11 with the Eq 14 regressor, applied as `path` says.
    MracMpc(OmegaPath),
}

impl KingLouieControl {
    /// A short name for tables and logs.
    pub fn name(&self) -> &'static str {
        match self {
            KingLouieControl::Nominal => "Nominal",
            KingLouieControl::MracMpc(OmegaPath::Input) => "MRAC/MPC (Eq 12, on u)",
            KingLouieControl::MracMpc(_) => "MRAC/MPC",
        }
    }
}

/// Goals of links 2–4.
#[derive(Clone, Debug, PartialEq)]
pub enum KingLouieGoals {
    /// Piecewise-constant goals: row `k` (links 2, 3, 4, deg) from `k · hold` s on.
    Steps {
        /// Goal rows, deg.
        goals_deg: Vec<[f64; NL]>,
        /// Time each row is held, s.
        hold: f64,
    },
    /// `amplitude · sin(2π f t)` per link, for `duration` s; MRAC then sets
    /// `q_ref = q_goal` (paper A).
    Sine {
        /// Amplitudes, deg.
        amplitude_deg: [f64; NL],
        /// Frequency, Hz.
        frequency_hz: f64,
        /// Length of the run, s.
        duration: f64,
    },
}

impl KingLouieGoals {
    /// The goals of links 2–4 at time `t`, rad.
    pub fn at(&self, t: f64) -> [f64; NL] {
        match self {
            KingLouieGoals::Steps { goals_deg, hold } => {
                let i = StepSequence {
                    values: (0..goals_deg.len()).map(|i| i as f64).collect(),
                    hold: *hold,
                }
                .at(t) as usize;
                goals_deg[i].map(deg_to_rad)
            }
            KingLouieGoals::Sine {
                amplitude_deg,
                frequency_hz,
                ..
            } => amplitude_deg.map(|a| {
                Sine {
                    amplitude: deg_to_rad(a),
                    frequency: *frequency_hz,
                    phase: 0.0,
                    offset: 0.0,
                }
                .at(t)
            }),
        }
    }

    /// Length of the run, s.
    pub fn duration(&self) -> f64 {
        match self {
            KingLouieGoals::Steps { goals_deg, hold } => goals_deg.len() as f64 * hold,
            KingLouieGoals::Sine { duration, .. } => *duration,
        }
    }
}

/// Step goals of links 2–4, deg, each held 10 s (assumed: paper A's Fig. 7 shows steps
/// of ±20–30° on this time scale; the exact sequence is not printed). Every link moves
/// at every step, in different directions, so the coupling is exercised.
pub const STEP_GOALS_DEG: [[f64; NL]; 5] = [
    [0.0, 0.0, 0.0],
    [20.0, -20.0, 30.0],
    [-10.0, 25.0, -20.0],
    [25.0, 10.0, 20.0],
    [0.0, 0.0, 0.0],
];

/// MPC weights of one link (the same for all three).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KingLouieWeights {
    /// Angle-error weight, 1/rad² (per step).
    pub q: f64,
    /// Terminal angle-error weight, 1/rad².
    pub q_terminal: f64,
    /// Pressure weight, 1/Pa² (picks the least co-contraction).
    pub r: f64,
    /// Pressure-move weight, 1/Pa² (the public node's "cost on changing p_des").
    pub r_delta: f64,
}

impl Default for KingLouieWeights {
    /// Assumed, tuned by hand on this model at 100 Hz (module docs): Q = 50 /rad² per
    /// step, a 1° error weighs as much as a 0.4 psi move (R_Δ = 100 /psi²); a terminal
    /// weight of 10 steps' worth pulls the plan onto the goal by the horizon's end.
    fn default() -> Self {
        let psi2 = PA_PER_PSI * PA_PER_PSI;
        KingLouieWeights {
            q: 50.0,
            q_terminal: 500.0,
            r: 1e-3 / psi2,
            r_delta: 100.0 / psi2,
        }
    }
}

/// MRAC tuning of links 2–4 (Eq 8–10).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KingLouieMracTuning {
    /// Reference-model rate α, 1/s (Eq 8).
    pub alpha: f64,
    /// Adaptation gain Γ, the same for every parameter (Eq 10).
    pub gamma: f64,
    /// Leakage σ, the same for every parameter (Eq 10).
    pub sigma: f64,
}

impl Default for KingLouieMracTuning {
    /// Assumed, tuned with no mass as the paper did: α = 1.5 1/s (≈2 s to 95 % of a
    /// step), Γ = 3e-5, σ = 0.05. Eq 14's entries are state times model gains (up to
    /// ≈250 1/s² times the angle), so Ω acts as a state feedback in the q̈ row; at
    /// 100 Hz, Γ = 1e-4 drives link 3 into a limit cycle (q_goal error 10°, Ω peaks
    /// ≈3000 rad/s²) and Γ = 1e-5 and 3e-5 leave Ω bounded (peaks 23 and 64 rad/s²)
    /// but already raise links 3–4's q_goal error over Γ = 0 (0.04° → 0.2–0.3°).
    fn default() -> Self {
        KingLouieMracTuning {
            alpha: 1.5,
            gamma: 3e-5,
            sigma: 0.05,
        }
    }
}

/// A payload change at a given time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PayloadEvent {
    /// When, s: applied at the first control tick at or after it.
    pub t: f64,
    /// The payload from then on, kg (0 removes it).
    pub payload_kg: f64,
}

/// One King Louie run's setup.
#[derive(Clone, Debug, PartialEq)]
pub struct KingLouieSetup {
    /// The controller.
    pub control: KingLouieControl,
    /// Payload of the truth arm at the start, kg (paper A: 0–3 lb; unknown to the
    /// controller).
    pub payload_kg: f64,
    /// Payload changes during the run, in time order (the pick-and-place trial).
    pub payload_events: Vec<PayloadEvent>,
    /// Goals of links 2–4.
    pub goals: KingLouieGoals,
    /// Controller sample time, s (the MPC's horizon is `HORIZON · dt_control`).
    pub dt_control: f64,
    /// Free moves of each joint's plan, 1–[`CONTROL_HORIZON`] (held after).
    pub control_horizon: usize,
    /// Time constant of the velocity filter, s.
    pub velocity_tau: f64,
    /// Plant RK4 steps per control sample.
    pub substeps: usize,
    /// MPC weights.
    pub weights: KingLouieWeights,
    /// Largest change of a pressure command per tick, Pa.
    pub du_max: f64,
    /// How the arm is split into joint models.
    pub split: CouplingSplit,
    /// Gain `L` of the offset-free disturbance estimate (0 = off; see the module docs).
    pub disturbance_gain: f64,
    /// MRAC tuning (MRAC/MPC only).
    pub mrac: KingLouieMracTuning,
    /// θ to start MRAC from (e.g. `θ_{m=0}`); `None` is zero.
    pub theta0: Option<Theta>,
    /// Angle sensor noise (1σ), deg.
    pub angle_noise_deg: f64,
    /// Pressure sensor noise (1σ), psi.
    pub pressure_noise_psi: f64,
    /// Seed of the sensor noise.
    pub seed: u64,
}

impl Default for KingLouieSetup {
    /// Nominal CT-MPC with the disturbance estimate, no payload, [`STEP_GOALS_DEG`],
    /// 100 Hz control, `N_u = 10`, the quasi-static split (module docs), 1 kHz RK4,
    /// 0.6 psi per tick (60 psi/s, assumed as the Grub's), velocity filter τ = 0.05 s,
    /// motion tracker noise 0.1° and pressure noise 0.05 psi (assumed).
    fn default() -> Self {
        KingLouieSetup {
            control: KingLouieControl::Nominal,
            payload_kg: 0.0,
            payload_events: Vec::new(),
            goals: KingLouieGoals::Steps {
                goals_deg: STEP_GOALS_DEG.to_vec(),
                hold: 10.0,
            },
            dt_control: 0.01,
            control_horizon: CONTROL_HORIZON,
            velocity_tau: 0.05,
            substeps: 10,
            weights: KingLouieWeights::default(),
            du_max: 0.6 * PA_PER_PSI,
            split: CouplingSplit::QuasiStatic,
            disturbance_gain: 0.3,
            mrac: KingLouieMracTuning::default(),
            theta0: None,
            angle_noise_deg: 0.1,
            pressure_noise_psi: 0.05,
            seed: 1,
        }
    }
}

impl KingLouieSetup {
    /// Paper A's nominal controller: the same stack without the disturbance estimate.
    pub fn paper_nominal() -> Self {
        KingLouieSetup {
            disturbance_gain: 0.0,
            ..KingLouieSetup::default()
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), SetupError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let mass = |v: f64| v.is_finite() && (0.0..=10.0).contains(&v);
        if !mass(self.payload_kg) {
            return Err(invalid(
                "payload_kg",
                format!("must be a finite mass in 0–10 kg, got {}", self.payload_kg),
            ));
        }
        let mut last = f64::NEG_INFINITY;
        for e in &self.payload_events {
            if !(e.t.is_finite() && e.t >= last && mass(e.payload_kg)) {
                return Err(invalid(
                    "payload_events",
                    "times must be finite and in order, masses in 0–10 kg",
                ));
            }
            last = e.t;
        }
        match &self.goals {
            KingLouieGoals::Steps { goals_deg, hold } => {
                if goals_deg.is_empty()
                    || goals_deg
                        .iter()
                        .flatten()
                        .any(|g| !g.is_finite() || g.abs() >= 120.0)
                {
                    return Err(invalid(
                        "goals",
                        "steps must be a non-empty list of angles within ±120°",
                    ));
                }
                if !positive(*hold) {
                    return Err(invalid("goals", "hold must be finite and > 0"));
                }
            }
            KingLouieGoals::Sine {
                amplitude_deg,
                frequency_hz,
                duration,
            } => {
                if amplitude_deg
                    .iter()
                    .any(|a| !a.is_finite() || a.abs() >= 120.0)
                    || !positive(*frequency_hz)
                    || !positive(*duration)
                {
                    return Err(invalid(
                        "goals",
                        "sine amplitudes within ±120°, frequency and duration > 0",
                    ));
                }
            }
        }
        if !positive(self.dt_control) || self.dt_control > self.goals.duration() {
            return Err(invalid("dt_control", "must be finite, > 0 and ≤ the run"));
        }
        if !(1..=CONTROL_HORIZON).contains(&self.control_horizon) {
            return Err(invalid(
                "control_horizon",
                format!("must be 1–{CONTROL_HORIZON}, got {}", self.control_horizon),
            ));
        }
        if !(self.velocity_tau.is_finite() && self.velocity_tau >= 0.0) {
            return Err(invalid("velocity_tau", "must be finite and ≥ 0"));
        }
        if self.substeps == 0 {
            return Err(invalid("substeps", "must be ≥ 1"));
        }
        let w = &self.weights;
        if ![w.q, w.q_terminal, w.r, w.r_delta]
            .iter()
            .all(|v| v.is_finite() && *v >= 0.0)
            || w.r + w.r_delta <= 0.0
        {
            return Err(invalid(
                "weights",
                "must be finite and ≥ 0, with r or r_delta > 0",
            ));
        }
        if !positive(self.du_max) {
            return Err(invalid("du_max", "must be finite and > 0"));
        }
        if !(self.disturbance_gain.is_finite() && (0.0..=1.0).contains(&self.disturbance_gain)) {
            return Err(invalid("disturbance_gain", "must be in 0–1"));
        }
        let m = &self.mrac;
        if ![m.alpha, m.gamma, m.sigma]
            .iter()
            .all(|v| v.is_finite() && *v >= 0.0)
        {
            return Err(invalid(
                "mrac",
                "alpha, gamma and sigma must be finite and ≥ 0",
            ));
        }
        if let Some(t) = &self.theta0 {
            if !t.iter().all(|v| v.is_finite()) {
                return Err(invalid("theta0", "must be finite"));
            }
        }
        if !(self.angle_noise_deg.is_finite() && self.angle_noise_deg >= 0.0) {
            return Err(invalid("angle_noise_deg", "must be finite and ≥ 0"));
        }
        if !(self.pressure_noise_psi.is_finite() && self.pressure_noise_psi >= 0.0) {
            return Err(invalid("pressure_noise_psi", "must be finite and ≥ 0"));
        }
        Ok(())
    }
}

/// The result of a King Louie run.
#[derive(Clone, Debug)]
pub struct KingLouieRun {
    /// The controller's name.
    pub controller: &'static str,
    /// Tick times, s.
    pub t: Vec<f64>,
    /// Goals of links 2–4 at each tick, rad.
    pub q_goal: Vec<[f64; NL]>,
    /// References the MPC tracked (MRAC's q_ref; q_goal without MRAC), rad.
    pub q_ref: Vec<[f64; NL]>,
    /// True state `[q̇, q, p⁺, p⁻]` (blocks of 4) at each tick.
    pub x: Vec<[f64; STATES]>,
    /// Measurement `[q, p⁺, p⁻]` (with noise) at each tick.
    pub y: Vec<[f64; 12]>,
    /// Applied pressure commands `[p⁺_des, p⁻_des]` at each tick, Pa.
    pub u: Vec<[f64; INPUTS]>,
    /// MRAC's Ω of links 2–4 at each tick (0 without MRAC), rad/s².
    pub omega: Vec<[f64; NL]>,
    /// Disturbance estimate b̂ of links 2–4 at each tick (0 when off), rad/s².
    pub disturbance: Vec<[f64; NL]>,
    /// Truth payload at each tick, kg.
    pub payload_kg: Vec<f64>,
    /// Solver iterations of links 2–4 at each tick.
    pub iterations: Vec<[usize; NL]>,
    /// Joint solves that did not end optimal.
    pub solver_failures: usize,
    /// θ at the end of the run (zero without MRAC).
    pub theta: Theta,
    /// Paper A's metrics of links 2–4 (angles in rad, times in s).
    pub metrics: [StepMetrics; NL],
}

impl KingLouieRun {
    /// Paper A's metrics of links 2, 3, 4 on one line, in degrees and seconds.
    pub fn summary(&self) -> String {
        let m = &self.metrics;
        let deg = softctl_plant::units::rad_to_deg;
        format!(
            "{}: RMS {:.2} {:.2} {:.2} deg, q_goal error {:.2} {:.2} {:.2} deg, 95% rise {:.2} {:.2} {:.2} s, solver failures {}",
            self.controller,
            deg(m[0].rms),
            deg(m[1].rms),
            deg(m[2].rms),
            deg(m[0].goal_error),
            deg(m[1].goal_error),
            deg(m[2].goal_error),
            m[0].rise_time,
            m[1].rise_time,
            m[2].rise_time,
            self.solver_failures
        )
    }

    /// Angle of link `l` (0 = link 2) at every tick, rad.
    pub fn link_angle(&self, l: usize) -> Vec<f64> {
        self.x.iter().map(|x| x[JOINTS + LINKS[l]]).collect()
    }
}

/// Chamber commands that hold `arm` still at `q` with the − chamber at
/// [`HOLD_PRESSURE`] (+ chamber clamped into the range).
pub fn holding_input(arm: &KingLouie, q: &SVector<f64, JOINTS>) -> SVector<f64, INPUTS> {
    let g = arm.chain().gravity(q);
    let mut u = SVector::<f64, INPUTS>::zeros();
    for i in 0..JOINTS {
        let j = &arm.params().joints[i];
        let torque = j.stiffness * q[i] + g[i];
        let pp = (torque + j.gamma_minus() * HOLD_PRESSURE) / j.gamma_plus();
        u[i] = pp.clamp(j.p_min, j.p_max);
        u[JOINTS + i] = HOLD_PRESSURE;
    }
    u
}

/// The controller stack.
struct Stack {
    model: KingLouie,
    mpc: Box<ArmCtMpc>,
    mrac: Option<ArmMrac>,
    velocity: [VelocityFilter; JOINTS],
    u_prev: SVector<f64, INPUTS>,
    dt: f64,
    gain: f64,
    split: CouplingSplit,
    alpha: f64,
    follow_goal: bool,
    bias: [f64; NL],
    /// Each link's predicted angle for this tick, from the last tick.
    predicted: Option<[f64; NL]>,
}

/// Output of one tick.
struct Decision {
    u: SVector<f64, INPUTS>,
    omega: [f64; NL],
    q_ref: [f64; NL],
    bias: [f64; NL],
    iterations: [usize; NL],
    failures: usize,
}

impl Stack {
    fn new(
        setup: &KingLouieSetup,
        x0: &SVector<f64, STATES>,
        u0: SVector<f64, INPUTS>,
    ) -> Result<Self, SetupError> {
        let model = KingLouie::default();
        let h = setup.dt_control;
        let w = &setup.weights;
        let weights = Weights {
            q: SMatrix::from_element(w.q),
            q_terminal: Some(SMatrix::from_element(w.q_terminal)),
            r: SMatrix::from_diagonal_element(w.r),
            r_delta: SMatrix::from_diagonal_element(w.r_delta),
        };
        let p = model.params();
        let limits = Limits {
            u_min: SVector::zeros(),
            u_max: SVector::repeat(p.joints[1].p_max),
            du_max: SVector::repeat(setup.du_max),
            // No joint-limit rows (module docs: the plant's end stops and the ±30° goals).
            ..Limits::default()
        };
        let settings = MpcSettings {
            control_horizon: Some(setup.control_horizon),
            ..MpcSettings::default()
        };
        let form = model.paper_form(x0);
        let mpc = ArmCtMpc::new(
            LINKS,
            h,
            &form,
            x0,
            &[weights; NL],
            &[limits; NL],
            &Scaling::inputs(PA_PER_PSI),
            &settings,
        )
        .map_err(SetupError::Mpc)?;
        let follow_goal = matches!(setup.goals, KingLouieGoals::Sine { .. });
        let mrac = match setup.control {
            KingLouieControl::MracMpc(path) => {
                let m = &setup.mrac;
                let settings = MracSettings {
                    dt: h,
                    alpha: SVector::repeat(m.alpha),
                    follow_goal,
                    gamma: SMatrix::repeat(m.gamma),
                    sigma: SMatrix::repeat(m.sigma),
                    path,
                    ..MracSettings::default()
                };
                Some(
                    ArmMrac::with_theta(settings, setup.theta0.unwrap_or_else(Theta::zeros))
                        .map_err(SetupError::Mrac)?,
                )
            }
            KingLouieControl::Nominal => None,
        };
        Ok(Stack {
            model,
            mpc: Box::new(mpc),
            mrac,
            velocity: [VelocityFilter::new(h, setup.velocity_tau); JOINTS],
            u_prev: u0,
            dt: h,
            gain: setup.disturbance_gain,
            split: setup.split,
            alpha: setup.mrac.alpha,
            follow_goal,
            bias: [0.0; NL],
            predicted: None,
        })
    }

    fn step(&mut self, q_goal: &[f64; NL], y: &SVector<f64, 12>) -> Decision {
        let mut x = SVector::<f64, STATES>::zeros();
        for i in 0..JOINTS {
            x[i] = self.velocity[i].update(y[i]);
        }
        x.fixed_rows_mut::<12>(JOINTS).copy_from(y);
        let form = self.model.coupling_form(&x, self.split);
        // Offset-free estimate from the last prediction error of each link's angle.
        let mut joints = [(SMatrix::<f64, 4, 4>::zeros(), SMatrix::<f64, 4, 4>::zeros()); NL];
        for (l, &j) in LINKS.iter().enumerate() {
            joints[l] = expm_and_integral(&joint_model(&form, &x, j).a, self.dt);
            if let Some(pred) = self.predicted {
                let f21 = joints[l].1[(1, 0)];
                let e = x[JOINTS + j] - pred[l];
                if self.gain > 0.0 && e.is_finite() && f21 > 0.0 {
                    self.bias[l] += self.gain * e / f21;
                }
            }
        }
        let (mut omega, mut q_ref, mut rate) = ([0.0; NL], *q_goal, [0.0; NL]);
        let mut accel = self.bias;
        if let Some(mrac) = &mut self.mrac {
            let phi = kl_regressor(&self.model.paper_form(&x), &x);
            let q = SVector::<f64, NL>::from_fn(|l, _| x[JOINTS + LINKS[l]]);
            let out = mrac.step(&SVector::from(*q_goal), &q, &phi);
            for l in 0..NL {
                omega[l] = out.omega[l];
                q_ref[l] = out.q_ref[l];
                rate[l] = out.q_ref_rate[l];
                accel[l] += mrac.path().drift_offset(omega[l]);
            }
        }
        let offsets: [SVector<f64, 4>; NL] =
            core::array::from_fn(|l| joints[l].1.column(0) * accel[l]);
        // The reference over the horizon: MRAC's reference model run forward (Eq 8,
        // exact for a held goal), or the goal held.
        let previews: [[SVector<f64, 1>; HORIZON]; NL] = core::array::from_fn(|l| {
            core::array::from_fn(|k| {
                if self.mrac.is_some() && !self.follow_goal && rate[l] != 0.0 {
                    let decay = (-self.alpha * self.dt * (k + 1) as f64).exp();
                    Vector1::new(q_goal[l] + (q_ref[l] - q_goal[l]) * decay)
                } else {
                    Vector1::new(q_ref[l])
                }
            })
        });
        let setpoints: [Preview<'_, SVector<f64, 1>, HORIZON>; NL] =
            core::array::from_fn(|l| Preview::Sequence(&previews[l]));
        let step = self.mpc.step(&form, &x, &self.u_prev, &setpoints, &offsets);
        let mut u = step.u;
        if let Some(mrac) = &self.mrac {
            if mrac.path() == OmegaPath::Input {
                let minv = self
                    .model
                    .chain()
                    .mass_matrix(&x.fixed_rows::<4>(JOINTS).into_owned());
                for (l, &j) in LINKS.iter().enumerate() {
                    let jp = &self.model.params().joints[j];
                    let inertia = minv[(j, j)];
                    let ui = joint_inputs(j);
                    let dir = SVector::<f64, 2>::new(
                        -inertia / (2.0 * jp.gamma_plus()),
                        inertia / (2.0 * jp.gamma_minus()),
                    );
                    let adj = mrac.path().adjust_input(
                        &SVector::<f64, 2>::new(u[ui[0]], u[ui[1]]),
                        omega[l],
                        &dir,
                    );
                    u[ui[0]] = adj[0].clamp(0.0, jp.p_max);
                    u[ui[1]] = adj[1].clamp(0.0, jp.p_max);
                }
            }
        }
        // Predict each link's angle at the next tick with the applied input.
        let mut predicted = [0.0; NL];
        for (l, &j) in LINKS.iter().enumerate() {
            let jm = joint_model(&form, &x, j);
            let s = joint_states(j);
            let ui = joint_inputs(j);
            let xi = SVector::<f64, 4>::from_fn(|r, _| x[s[r]]);
            let ul = SVector::<f64, 2>::new(u[ui[0]], u[ui[1]]);
            let (e, f) = joints[l];
            let next = e * xi + f * (jm.b * ul + jm.d) + offsets[l];
            predicted[l] = next[1];
        }
        self.predicted = Some(predicted);
        self.u_prev = u;
        let mut failures = 0;
        let iterations = core::array::from_fn(|l| {
            failures += usize::from(!step.info[l].status.is_optimal());
            step.info[l].iterations as usize
        });
        Decision {
            u,
            omega,
            q_ref,
            bias: self.bias,
            iterations,
            failures,
        }
    }

    fn theta(&self) -> Theta {
        self.mrac
            .as_ref()
            .map(|m| *m.theta())
            .unwrap_or_else(Theta::zeros)
    }
}

/// Runs one King Louie setup in closed loop: the truth arm at 1/`substeps` of the
/// control sample by RK4, payload events applied at the first tick at or after their
/// time, and the controller seeing only the noisy sensors. The arm starts at rest at
/// the first goal with the chamber pressures that hold it there (link 1 at 0).
pub fn run_king_louie(setup: &KingLouieSetup) -> Result<KingLouieRun, SetupError> {
    setup.validate()?;
    let mut arm = KingLouie::default();
    arm.set_payload(setup.payload_kg);
    let dt = setup.dt_control;
    let ticks = (setup.goals.duration() / dt).round() as usize;
    let g0 = setup.goals.at(0.0);
    let mut q0 = SVector::<f64, JOINTS>::zeros();
    for (l, &j) in LINKS.iter().enumerate() {
        q0[j] = g0[l];
    }
    let u0 = holding_input(&arm, &q0);
    let mut x = SVector::<f64, STATES>::zeros();
    for i in 0..JOINTS {
        x[JOINTS + i] = q0[i];
        x[2 * JOINTS + i] = u0[i];
        x[3 * JOINTS + i] = u0[JOINTS + i];
    }
    let mut stack = Stack::new(setup, &x, u0)?;
    let angle = deg_to_rad(setup.angle_noise_deg);
    let pressure = setup.pressure_noise_psi * PA_PER_PSI;
    let std_dev = SVector::<f64, 12>::from_fn(|k, _| if k < JOINTS { angle } else { pressure });
    let mut noise = SensorNoise::new(std_dev, setup.seed);
    let mut out = KingLouieRun {
        controller: setup.control.name(),
        t: Vec::with_capacity(ticks),
        q_goal: Vec::with_capacity(ticks),
        q_ref: Vec::with_capacity(ticks),
        x: Vec::with_capacity(ticks),
        y: Vec::with_capacity(ticks),
        u: Vec::with_capacity(ticks),
        omega: Vec::with_capacity(ticks),
        disturbance: Vec::with_capacity(ticks),
        payload_kg: Vec::with_capacity(ticks),
        iterations: Vec::with_capacity(ticks),
        solver_failures: 0,
        theta: Theta::zeros(),
        metrics: [step_metrics(&[], &[], 1.0); NL],
    };
    let mut next_event = 0;
    for k in 0..ticks {
        let t = k as f64 * dt;
        while next_event < setup.payload_events.len()
            && setup.payload_events[next_event].t <= t + 1e-9
        {
            arm.set_payload(setup.payload_events[next_event].payload_kg);
            next_event += 1;
        }
        let y = noise.corrupt(&arm.measure(&x));
        let q_goal = setup.goals.at(t);
        let d = stack.step(&q_goal, &y);
        let u = arm.saturate(&d.u);
        out.t.push(t);
        out.q_goal.push(q_goal);
        out.q_ref.push(d.q_ref);
        out.x.push(x.into());
        out.y.push(y.into());
        out.u.push(u.into());
        out.omega.push(d.omega);
        out.disturbance.push(d.bias);
        out.payload_kg.push(arm.payload());
        out.iterations.push(d.iterations);
        out.solver_failures += d.failures;
        x = simulate_hold(&arm, t, &x, &u, dt, setup.substeps);
    }
    out.theta = stack.theta();
    out.metrics = core::array::from_fn(|l| {
        let goal: Vec<f64> = out.q_goal.iter().map(|g| g[l]).collect();
        step_metrics(&goal, &out.link_angle(l), dt)
    });
    Ok(out)
}

impl KingLouieRun {
    /// Writes the run as an MCAP log: `/king_louie/state`, `/king_louie/measurement`,
    /// `/king_louie/reference`, `/king_louie/input` and `/king_louie/controller`, one
    /// message per control tick. Fields are numbered by joint, 1–4 as in the paper.
    pub fn write_mcap(&self, path: impl AsRef<Path>) -> Result<PathBuf, LogError> {
        let mut log = McapLog::create(path)?;
        let per_joint =
            |prefix: &str, unit: &str, what: &str, range: std::ops::RangeInclusive<usize>| {
                range
                    .map(|i| {
                        (
                            format!("{prefix}{i}_{unit}"),
                            format!("{what} of joint {i}"),
                        )
                    })
                    .collect::<Vec<_>>()
            };
        let state_fields: Vec<(String, String)> = [
            per_joint("qd", "rad_s", "velocity, rad/s,", 1..=4),
            per_joint("q", "rad", "angle, rad,", 1..=4),
            per_joint("p_plus", "pa", "+ chamber pressure, Pa gauge,", 1..=4),
            per_joint("p_minus", "pa", "− chamber pressure, Pa gauge,", 1..=4),
        ]
        .concat();
        let meas_fields = state_fields[JOINTS..].to_vec();
        let reference_fields: Vec<(String, String)> = [
            per_joint("q_goal", "rad", "goal angle, rad,", 2..=4),
            per_joint(
                "q_ref",
                "rad",
                "reference angle tracked by the MPC, rad,",
                2..=4,
            ),
        ]
        .concat();
        let input_fields: Vec<(String, String)> = [
            per_joint("p_plus_des", "pa", "commanded + pressure, Pa gauge,", 1..=4),
            per_joint(
                "p_minus_des",
                "pa",
                "commanded − pressure, Pa gauge,",
                1..=4,
            ),
        ]
        .concat();
        let mut controller_fields: Vec<(String, String)> = [
            per_joint("omega", "rad_s2", "MRAC Ω, rad/s²,", 2..=4),
            per_joint(
                "disturbance",
                "rad_s2",
                "disturbance estimate, rad/s²,",
                2..=4,
            ),
            per_joint(
                "solver_iterations",
                "count",
                "QP iterations this tick",
                2..=4,
            ),
        ]
        .concat();
        controller_fields.push(("payload_kg".into(), "truth payload, kg".into()));
        let state = log.channel(
            "/king_louie/state",
            "softctl.KingLouieState",
            &as_refs(&state_fields),
        )?;
        let meas = log.channel(
            "/king_louie/measurement",
            "softctl.KingLouieMeasurement",
            &as_refs(&meas_fields),
        )?;
        let reference = log.channel(
            "/king_louie/reference",
            "softctl.KingLouieReference",
            &as_refs(&reference_fields),
        )?;
        let input = log.channel(
            "/king_louie/input",
            "softctl.KingLouieCommand",
            &as_refs(&input_fields),
        )?;
        let controller = log.channel(
            "/king_louie/controller",
            "softctl.KingLouieControllerStatus",
            &as_refs(&controller_fields),
        )?;
        for k in 0..self.t.len() {
            let t = self.t[k];
            log.write(state, t, &self.x[k])?;
            log.write(meas, t, &self.y[k])?;
            log.write(reference, t, &[self.q_goal[k], self.q_ref[k]].concat())?;
            log.write(input, t, &self.u[k])?;
            let mut c: Vec<f64> = [self.omega[k], self.disturbance[k]].concat();
            c.extend(self.iterations[k].iter().map(|&i| i as f64));
            c.push(self.payload_kg[k]);
            log.write(controller, t, &c)?;
        }
        log.finish()
    }
}

/// Borrowed `(name, description)` pairs for [`McapLog::channel`].
fn as_refs(v: &[(String, String)]) -> Vec<(&str, &str)> {
    v.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn short_steps() -> KingLouieGoals {
        KingLouieGoals::Steps {
            goals_deg: vec![[0.0, 0.0, 0.0], [20.0, -20.0, 30.0], [-10.0, 25.0, -20.0]],
            hold: 8.0,
        }
    }

    #[test]
    fn nominal_ct_mpc_reaches_the_step_goals_within_the_limits() {
        let setup = KingLouieSetup {
            goals: short_steps(),
            ..KingLouieSetup::default()
        };
        let r = run_king_louie(&setup).unwrap();
        assert_eq!(r.solver_failures, 0);
        for (l, m) in r.metrics.iter().enumerate() {
            assert_eq!(m.steps, 3);
            // Measured 0.1°, 0.1°, 0.1°: the goal is held to well under 0.5°.
            assert!(m.goal_error < deg_to_rad(0.5), "link {}: {m:?}", l + 2);
            assert!(m.rise_time < 3.0, "link {}: {m:?}", l + 2);
        }
        let p_max = 20.0 * PA_PER_PSI;
        assert!(r
            .u
            .iter()
            .flatten()
            .all(|p| (0.0..=p_max + 1e-9).contains(p)));
        for w in r.u.windows(2) {
            for a in 0..INPUTS {
                assert!((w[1][a] - w[0][a]).abs() <= setup.du_max * (1.0 + 1e-9));
            }
        }
        // Joint 0 is held by constant commands and stays near 0.
        assert!(r.u.iter().all(|u| u[0] == r.u[0][0] && u[4] == r.u[0][4]));
        assert!(r.x.iter().all(|x| x[JOINTS].abs() < deg_to_rad(1.0)));
    }

    /// Angle range of each link over the last 2 s of every step, rad: a settled arm
    /// stays within noise of a constant, a limit cycle does not.
    fn settled_spread(r: &KingLouieRun, hold: f64) -> [f64; NL] {
        let per = (hold / 0.01).round() as usize;
        let tail = (2.0 / 0.01) as usize;
        core::array::from_fn(|l| {
            let q = r.link_angle(l);
            q.chunks(per)
                .map(|c| {
                    let t = &c[c.len() - tail..];
                    let hi = t.iter().fold(f64::NEG_INFINITY, |m, v| m.max(*v));
                    let lo = t.iter().fold(f64::INFINITY, |m, v| m.min(*v));
                    hi - lo
                })
                .fold(0.0, f64::max)
        })
    }

    #[test]
    fn nominal_ct_mpc_with_the_paper_payload_settles_on_the_goals() {
        let r = run_king_louie(&KingLouieSetup {
            goals: short_steps(),
            payload_kg: PAPER_PAYLOAD_KG,
            ..KingLouieSetup::default()
        })
        .unwrap();
        assert_eq!(r.solver_failures, 0);
        let spread = settled_spread(&r, 8.0);
        for (l, m) in r.metrics.iter().enumerate() {
            // Measured 0.5°, 0.2°, 0.1° q_goal error and ≤ 1.1 s rise: the 3 lb the
            // controller does not know costs a few tenths of a degree. The old 20 Hz
            // block split ran into a ≈2 s limit cycle with errors of 50–60°.
            assert!(m.goal_error < deg_to_rad(1.5), "link {}: {m:?}", l + 2);
            assert!(m.rise_time < 3.0, "link {}: {m:?}", l + 2);
            assert!(spread[l] < deg_to_rad(1.0), "link {}: {spread:?}", l + 2);
        }
        let peak = r.link_angle(0).iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(peak < deg_to_rad(45.0), "link 2 peak {peak}");
    }

    #[test]
    fn paper_nominal_with_the_paper_payload_is_stable_but_sags() {
        let r = run_king_louie(&KingLouieSetup {
            goals: short_steps(),
            payload_kg: PAPER_PAYLOAD_KG,
            ..KingLouieSetup::paper_nominal()
        })
        .unwrap();
        let spread = settled_spread(&r, 8.0);
        for l in 0..NL {
            assert!(spread[l] < deg_to_rad(1.0), "link {}: {spread:?}", l + 2);
        }
        // Eq 6 alone has no integral action: the shoulder sags by roughly the unmodelled
        // gravity torque over the joint's stiffness (≈9 N·m / 12.3 N·m/rad); measured
        // 35°.
        let m = &r.metrics[0];
        assert!(
            (deg_to_rad(20.0)..deg_to_rad(50.0)).contains(&m.goal_error),
            "{m:?}"
        );
    }

    #[test]
    fn a_payload_event_changes_the_plant_at_its_tick() {
        let setup = KingLouieSetup {
            goals: KingLouieGoals::Steps {
                goals_deg: vec![[0.0; NL]],
                hold: 6.0,
            },
            payload_events: vec![
                PayloadEvent {
                    t: 2.0,
                    payload_kg: PAPER_PAYLOAD_KG,
                },
                PayloadEvent {
                    t: 4.0,
                    payload_kg: 0.0,
                },
            ],
            ..KingLouieSetup::default()
        };
        let r = run_king_louie(&setup).unwrap();
        let (attach, detach) = (200, 400); // 2 s and 4 s at 100 Hz
        assert_eq!(r.payload_kg[attach - 1], 0.0);
        assert_eq!(r.payload_kg[attach], PAPER_PAYLOAD_KG);
        assert_eq!(r.payload_kg[detach - 1], PAPER_PAYLOAD_KG);
        assert_eq!(r.payload_kg[detach], 0.0);
        // The shoulder (link 2) sags after the attach: the gravity torque jumped by
        // m g × reach ≈ 9 N·m, which the held pressures cannot carry.
        let q = r.link_angle(0);
        assert!(q[attach - 1].abs() < deg_to_rad(1.0));
        assert!(
            q[attach + 20] < q[attach - 1] - deg_to_rad(2.0),
            "{:?}",
            &q[attach..attach + 21]
        );
        let mut arm = KingLouie::default();
        let qs = SVector::<f64, JOINTS>::from_fn(|i, _| r.x[attach][JOINTS + i]);
        let g0 = arm.chain().gravity(&qs)[1];
        arm.set_payload(PAPER_PAYLOAD_KG);
        assert!(arm.chain().gravity(&qs)[1] - g0 > 8.0);
    }

    #[test]
    fn mrac_omega_stays_finite_and_bounded() {
        let r = run_king_louie(&KingLouieSetup {
            control: KingLouieControl::MracMpc(OmegaPath::PredictionModel),
            goals: short_steps(),
            disturbance_gain: 0.0,
            ..KingLouieSetup::default()
        })
        .unwrap();
        assert!(r.omega.iter().flatten().all(|w| w.is_finite()));
        assert!(
            r.omega.iter().flatten().any(|w| w.abs() > 1e-6),
            "Ω never moved"
        );
        // Bounded (measured peak 64 rad/s²): Eq 14's pressure entries of the light
        // distal links reach ≈1000 rad/s², so Ω is bounded well below them. With
        // Γ = 1e-4 the peak is ≈3e3 rad/s²: the adaptation destabilises link 3.
        let peak = r.omega.iter().flatten().fold(0.0f64, |m, w| m.max(w.abs()));
        assert!(peak < 500.0, "peak Ω {peak}");
        assert!(r.theta.iter().all(|t| t.is_finite()) && r.theta.amax() > 0.0);
        // A loaded trial starts from the saved θ.
        let from = run_king_louie(&KingLouieSetup {
            control: KingLouieControl::MracMpc(OmegaPath::PredictionModel),
            goals: KingLouieGoals::Steps {
                goals_deg: vec![[0.0; NL]],
                hold: 0.1,
            },
            theta0: Some(r.theta),
            mrac: KingLouieMracTuning {
                gamma: 0.0,
                ..KingLouieMracTuning::default()
            },
            payload_kg: PAPER_PAYLOAD_KG,
            ..KingLouieSetup::default()
        })
        .unwrap();
        assert_eq!(from.theta, r.theta);
    }

    #[test]
    fn bad_setups_name_the_field() {
        let cases: [(KingLouieSetup, &str); 4] = [
            (
                KingLouieSetup {
                    payload_kg: -1.0,
                    ..KingLouieSetup::default()
                },
                "payload_kg",
            ),
            (
                KingLouieSetup {
                    payload_events: vec![
                        PayloadEvent {
                            t: 5.0,
                            payload_kg: 1.0,
                        },
                        PayloadEvent {
                            t: 1.0,
                            payload_kg: 0.0,
                        },
                    ],
                    ..KingLouieSetup::default()
                },
                "payload_events",
            ),
            (
                KingLouieSetup {
                    goals: KingLouieGoals::Steps {
                        goals_deg: vec![[0.0, f64::NAN, 0.0]],
                        hold: 1.0,
                    },
                    ..KingLouieSetup::default()
                },
                "goals",
            ),
            (
                KingLouieSetup {
                    dt_control: 0.0,
                    ..KingLouieSetup::default()
                },
                "dt_control",
            ),
        ];
        for (setup, field) in cases {
            let e = run_king_louie(&setup).unwrap_err().to_string();
            assert!(e.starts_with(field), "{e}");
        }
    }

    #[test]
    fn the_log_holds_every_tick_of_the_run() {
        let r = run_king_louie(&KingLouieSetup {
            goals: KingLouieGoals::Steps {
                goals_deg: vec![[0.0; NL], [10.0, -10.0, 10.0]],
                hold: 3.0,
            },
            ..KingLouieSetup::default()
        })
        .unwrap();
        let path =
            std::env::temp_dir().join(format!("softctl-king-louie-{}.mcap", std::process::id()));
        r.write_mcap(&path).unwrap();
        let state = crate::log::read_topic(&path, "/king_louie/state").unwrap();
        assert_eq!(state.len(), r.t.len());
        let k = 77;
        assert!((state[k].0 - r.t[k]).abs() < 1e-9);
        assert_eq!(state[k].1["q3_rad"], r.x[k][JOINTS + 2]);
        let input = crate::log::read_topic(&path, "/king_louie/input").unwrap();
        assert_eq!(input[k].1["p_minus_des4_pa"], r.u[k][7]);
        let reference = crate::log::read_topic(&path, "/king_louie/reference").unwrap();
        assert_eq!(reference[k].1["q_goal2_rad"], r.q_goal[k][0]);
        let c = crate::log::read_topic(&path, "/king_louie/controller").unwrap();
        assert_eq!(c[k].1["payload_kg"], 0.0);
        let m = crate::log::read_topic(&path, "/king_louie/measurement").unwrap();
        assert_eq!(m[k].1["p_plus2_pa"], r.y[k][5]);
        std::fs::remove_file(path).unwrap();
    }
}
