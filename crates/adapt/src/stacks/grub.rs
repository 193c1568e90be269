//! Paper A's Grub controllers: PID, nominal MPC and MRAC/MPC (Eq 7 or Eq 12), each
//! optionally with the RLS inertia estimate of Section III alongside.
//!
//! One MPC tick, as `DESIGN.md` draws it:
//!
//! ```text
//! sensors y = [q, p⁺, p⁻] ─► x̂ = [q̇ (filtered difference), q, p⁺, p⁻]
//!   MRAC (Eq 8–11): q_goal ─► q_ref, q_err, θ, Ω        (MRAC/MPC only)
//!   model (Eq 1): ẋ = A x + B u + M⁻¹G(q̂)  [− Ω in the q̈ row: Eq 7]
//!   exact ZOH ─► MPC tracking q_ref (MRAC) or q_goal (nominal) over N = 20 steps
//!   (box, rate, soft joint limits) ─► u
//!   [u − Ω g: Eq 12, the input-side variant]
//! ```
//!
//! The reference has one channel, the goal angle `q_goal` (rad).

use crate::controller::{Controller, Reference, Telemetry};
use crate::estimate::VelocityFilter;
use crate::mrac::{Mrac, MracSettings, OmegaPath};
use crate::pid::{AntiWindup, IsaGains, Pid, PidSettings};
use crate::regressor::{grub as grub_regressor, GRUB_PARAMS};
use crate::rls::{GrubInertiaEstimator, RlsSettings};
use crate::AdaptError;
use nalgebra::{SMatrix, SVector, Vector1, Vector2, Vector3, Vector4};
use softctl_mpc::{
    ActiveSetSettings, GrubMpc, Limits, LinearModel, MpcError, MpcSettings, Preview, Scaling,
    Weights,
};
use softctl_plant::discretize::expm_and_integral;
use softctl_plant::grub::{Grub, GrubParams};
use softctl_plant::units::PA_PER_PSI;

/// Measurements `[q, p⁺, p⁻]`.
pub const NY: usize = 3;
/// Inputs `[p⁺_des, p⁻_des]`.
pub const NU: usize = 2;
/// Reference channels: `q_goal`.
pub const NR: usize = 1;

/// Mean chamber pressure of the PID's pressure difference and of the start, Pa
/// (assumed: half the 0–20 psig range, so either chamber can take the whole difference).
pub const BASE_PRESSURE: f64 = 10.0 * PA_PER_PSI;

/// Why a Grub stack cannot be built.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum StackError {
    /// The MPC refused its problem.
    Mpc(MpcError),
    /// An adaptation, estimator or baseline refused its settings.
    Adapt(AdaptError),
}

impl core::fmt::Display for StackError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            StackError::Mpc(e) => write!(f, "MPC: {e}"),
            StackError::Adapt(e) => write!(f, "{e}"),
        }
    }
}

impl core::error::Error for StackError {}

impl From<MpcError> for StackError {
    fn from(e: MpcError) -> Self {
        StackError::Mpc(e)
    }
}

impl From<AdaptError> for StackError {
    fn from(e: AdaptError) -> Self {
        StackError::Adapt(e)
    }
}

/// What a Grub stack reports each tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GrubStatus {
    /// MRAC's Ω, rad/s² (0 without MRAC).
    pub omega: f64,
    /// The reference the controller tracked (MRAC's q_ref, else q_goal), rad.
    pub q_ref: f64,
    /// QP iterations this tick (0 for PID).
    pub iterations: u32,
    /// Whether the solve ended optimal (always for PID).
    pub optimal: bool,
    /// RLS inertia estimate, kg·m² (NaN when the estimate is off).
    pub inertia_estimate: f64,
}

impl Telemetry for GrubStatus {
    const FIELDS: &'static [(&'static str, &'static str)] = &[
        ("omega_rad_s2", "MRAC Ω, rad/s²"),
        ("q_ref_rad", "reference the controller tracked, rad"),
        ("solver_iterations", "QP iterations this tick"),
        ("solver_optimal", "1 if the solve ended optimal, else 0"),
        (
            "inertia_estimate_kg_m2",
            "RLS inertia estimate, kg·m² (null when off)",
        ),
    ];

    fn values(&self, out: &mut [f64]) {
        out[0] = self.omega;
        out[1] = self.q_ref;
        out[2] = self.iterations as f64;
        out[3] = if self.optimal { 1.0 } else { 0.0 };
        out[4] = self.inertia_estimate;
    }

    fn solved(&self) -> bool {
        self.optimal
    }
}

/// A Grub whose tip mass gives it inertia `inertia` (kg·m²), the other parameters
/// default: the controller's model of paper A (I = 0.1 kg·m²; Fig. 3 also 0.01 and 1).
pub fn model_with_inertia(inertia: f64) -> Grub {
    let p = GrubParams::default();
    let payload = (inertia - p.link_inertia) / (p.tip_distance * p.tip_distance);
    Grub::new(GrubParams { payload, ..p })
}

/// Smallest (filtered) known torque that updates the inertia estimate, N·m (assumed:
/// five times the torque the pressure-sensor noise alone makes, 2 · 0.05 psi ·
/// 1.35 N·m/psi, before the low-pass). Near rest τ_known and q̈ are both noise, and
/// updating on them lets the forgetting factor drift the estimate.
pub const EXCITATION_TORQUE: f64 = 0.5;

/// Paper A's Section III: the Grub's inertia by recursive least squares
/// ([`GrubInertiaEstimator`]: `q̈ = (1/I) τ_known`), run on the sensors alone.
///
/// The acceleration is the central second difference of the angle samples,
/// `(q₀ − 2q₁ + q₂)/h²`. That difference is not `q̈` at the middle sample but its
/// average under a triangle of half-width `h` — at 20 Hz it flattens a step response's
/// acceleration peaks by several per cent, and an estimate regressed on `τ_known` at the
/// middle sample comes out that much high. The regressor is therefore averaged the
/// same way, matched to second order: `(τ₀ + 10 τ₁ + τ₂)/12` (the triangle's weights
/// for a quadratic `τ`), which cancels the difference's droop to fourth order in
/// `ωh`. `τ_known` (chambers, stiffness, damping, gravity of the known tip mass: only
/// `I` is unknown) at each sample uses the central difference of the angles for `q̇`,
/// so the regression runs two samples behind the newest measurement.
#[derive(Clone, Debug)]
pub struct InertiaEstimate {
    model: Grub,
    rls: GrubInertiaEstimator,
    initial: GrubInertiaEstimator,
    h: f64,
    /// The last five measurements `[q, p⁺, p⁻]`, newest first.
    history: [Option<Vector3<f64>>; 5],
    /// Both sides of the regression through the same low-pass: `[q̈, τ]` after the
    /// first and after the second of two first-order stages.
    filtered: [[f64; 2]; 2],
    /// Pole of each stage.
    pole: f64,
}

/// Corner of the low-pass both sides of the RLS regression pass through, as a fraction
/// of the sample rate (assumed, measured on the 3 lb Grub at 20 Hz: 4 Hz leaves a 3 %
/// bias from the step responses' fast content, 1 Hz passes too little excitation
/// through the gate; 1.5 Hz, i.e. 0.075 of the rate, ends within 1.3–3.4 % over five
/// seeds), at most [`REGRESSION_CORNER_MAX_HZ`].
pub const REGRESSION_CORNER_PER_RATE: f64 = 0.075;

/// Largest corner of the regression's low-pass, Hz (assumed, measured with 100 Hz
/// sensors: 3 Hz keeps every seed of 1–5 within ±5 % from the first step on and ends
/// within 0.6 %; at 1.5 Hz seed 5 left the band until 0.55 s after the first step).
pub const REGRESSION_CORNER_MAX_HZ: f64 = 3.0;

impl InertiaEstimate {
    /// The estimate on a Grub `model` (whose tip-mass torque is known) sampled every
    /// `h` s, from the guess `initial` (kg·m²).
    pub fn new(model: &Grub, initial: f64, h: f64) -> Result<Self, AdaptError> {
        let mut rls = GrubInertiaEstimator::new(RlsSettings::default(), initial)?;
        rls.excitation_torque = EXCITATION_TORQUE;
        Ok(InertiaEstimate {
            model: *model,
            initial: rls.clone(),
            rls,
            h,
            history: [None; 5],
            filtered: [[0.0; 2]; 2],
            pole: libm::exp(
                -2.0 * core::f64::consts::PI
                    * (REGRESSION_CORNER_PER_RATE / h).min(REGRESSION_CORNER_MAX_HZ)
                    * h,
            ),
        })
    }

    /// The known torque at history sample `k` (1–3), `q̇` by central difference.
    fn torque(&self, k: usize) -> Option<f64> {
        let (next, here, prev) = (self.history[k - 1]?, self.history[k]?, self.history[k + 1]?);
        let qd = (next[0] - prev[0]) / (2.0 * self.h);
        Some(GrubInertiaEstimator::known_torque(
            &self.model,
            &Vector4::new(qd, here[0], here[1], here[2]),
        ))
    }

    /// The estimate after measurement `y`, kg·m².
    pub fn update(&mut self, y: &Vector3<f64>) -> f64 {
        if !y.iter().all(|v| v.is_finite()) {
            return self.rls.inertia();
        }
        self.history.rotate_right(1);
        self.history[0] = Some(*y);
        if let (Some(t1), Some(t2), Some(t3)) = (self.torque(1), self.torque(2), self.torque(3)) {
            let (q1, q2, q3) = (
                self.history[1].map_or(0.0, |v| v[0]),
                self.history[2].map_or(0.0, |v| v[0]),
                self.history[3].map_or(0.0, |v| v[0]),
            );
            let qdd = (q1 - 2.0 * q2 + q3) / (self.h * self.h);
            let mut v = [qdd, (t1 + 10.0 * t2 + t3) / 12.0];
            for stage in self.filtered.iter_mut() {
                for (s, x) in stage.iter_mut().zip(v.iter_mut()) {
                    *s = self.pole * *s + (1.0 - self.pole) * *x;
                    *x = *s;
                }
            }
            self.rls.update_torque(v[1], v[0]);
        }
        self.rls.inertia()
    }

    /// Back to the initial guess.
    pub fn reset(&mut self) {
        self.rls = self.initial.clone();
        self.history = [None; 5];
        self.filtered = [[0.0; 2]; 2];
    }
}

/// Settings of the Grub's RLS inertia estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InertiaEstimateSettings {
    /// The Grub whose known torques the regression uses (the truth's tip mass is known
    /// to the estimate; only `I` is not).
    pub model: Grub,
    /// Initial guess, kg·m².
    pub initial: f64,
    /// Sample time of the measurements it reads, s: the sensors' when they sample
    /// faster than the controller ticks (each sample between ticks arrives through
    /// [`Controller::observe`]); `None`, the controller's.
    pub sensor_dt: Option<f64>,
}

fn estimate(
    settings: &Option<InertiaEstimateSettings>,
    h: f64,
) -> Result<Option<InertiaEstimate>, AdaptError> {
    match settings {
        Some(s) => Ok(Some(InertiaEstimate::new(
            &s.model,
            s.initial,
            s.sensor_dt.unwrap_or(h),
        )?)),
        None => Ok(None),
    }
}

/// Settings of [`GrubPidStack`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GrubPidSettings {
    /// ISA gains, Pa of pressure difference per rad.
    pub gains: IsaGains,
    /// Sample time, s.
    pub dt: f64,
    /// The RLS inertia estimate alongside (`None`: off).
    pub inertia_estimate: Option<InertiaEstimateSettings>,
}

impl Default for GrubPidSettings {
    /// Gains in Pa of pressure difference per rad (assumed, tuned by hand on the 3 lb
    /// Grub: the loop must beat the loaded link's ≈1.9 N·m/rad net negative stiffness,
    /// and K_c ≥ 40 psi/rad with the 0.28 s pressure lag goes unstable) at 100 Hz (at
    /// 20 Hz the loop with that lag goes unstable).
    fn default() -> Self {
        GrubPidSettings {
            gains: IsaGains {
                kc: 25.0 * PA_PER_PSI,
                ti: 4.0,
                td: 0.3,
            },
            dt: 0.01,
            inertia_estimate: None,
        }
    }
}

/// ISA PID on the chamber pressure difference around [`BASE_PRESSURE`]:
/// `p± = BASE ± diff/2`.
#[derive(Clone, Debug)]
pub struct GrubPidStack {
    pid: Pid,
    inertia: Option<InertiaEstimate>,
    initial: (Pid, Option<InertiaEstimate>),
}

impl GrubPidStack {
    /// The stack for `settings`.
    pub fn new(settings: &GrubPidSettings) -> Result<Self, StackError> {
        let max_diff = 2.0 * BASE_PRESSURE;
        let pid = Pid::new(PidSettings {
            gains: settings.gains,
            dt: settings.dt,
            output_min: -max_diff,
            output_max: max_diff,
            derivative_on_measurement: true,
            anti_windup: AntiWindup::BackCalculation {
                tracking_time: None,
            },
            ..PidSettings::default()
        })?;
        let inertia = estimate(&settings.inertia_estimate, settings.dt)?;
        Ok(GrubPidStack {
            pid: pid.clone(),
            inertia: inertia.clone(),
            initial: (pid, inertia),
        })
    }
}

impl Controller<NY, NU, NR> for GrubPidStack {
    type Status = GrubStatus;

    fn step(
        &mut self,
        t: f64,
        y: &SVector<f64, NY>,
        r: &dyn Reference<NR>,
    ) -> (SVector<f64, NU>, GrubStatus) {
        let q_goal = r.at(t)[0];
        let diff = self.pid.step(q_goal, y[0]).u;
        let u = Vector2::new(BASE_PRESSURE + diff / 2.0, BASE_PRESSURE - diff / 2.0);
        let inertia_estimate = self.inertia.as_mut().map_or(f64::NAN, |e| e.update(y));
        (
            u,
            GrubStatus {
                omega: 0.0,
                q_ref: q_goal,
                iterations: 0,
                optimal: true,
                inertia_estimate,
            },
        )
    }

    fn observe(&mut self, _t: f64, y: &SVector<f64, NY>) {
        if let Some(e) = &mut self.inertia {
            e.update(y);
        }
    }

    fn reset(&mut self) {
        (self.pid, self.inertia) = self.initial.clone();
    }
}

/// Largest control horizon of the Grub's MPC, moves ([`GrubMpcSettings::control_horizon`]
/// ≤ this; the shipped default). Assumed (the paper gives no horizons): 10 free moves,
/// the last held to the end of the 20-step horizon. Measured on the shipped Grub
/// scenarios against all 20 moves free: RMS errors within 0.1 %, q_goal errors within
/// 0.001°, rise times equal (every figure the README prints but one q_goal, 0.107° →
/// 0.108°, unchanged), with half the QP's variables and 37 % of its memory
/// (`softctl_mpc::GrubMpc`: 38 088 B, 103 432 B with 20 free moves).
pub const CONTROL_HORIZON: usize = 10;

/// MRAC of the Grub: Eq 13's six parameters, one joint.
pub type GrubMrac = Mrac<GRUB_PARAMS, 1>;

/// Settings of [`GrubMpcStack`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GrubMpcSettings {
    /// The controller's model of the Grub (paper A: I = 0.1 kg·m²).
    pub model: Grub,
    /// Sample time, s.
    pub dt: f64,
    /// Free moves of the plan, 1–[`CONTROL_HORIZON`] (held to the end of the
    /// 20-step horizon after).
    pub control_horizon: usize,
    /// Angle-error weight, 1/rad² per step.
    pub q: f64,
    /// Pressure weight, 1/Pa² (picks the least co-contraction).
    pub r: f64,
    /// Pressure-move weight, 1/Pa².
    pub r_delta: f64,
    /// Largest change of a pressure command per tick, Pa.
    pub du_max: f64,
    /// Soft joint-limit penalties: linear (exact L1) and quadratic.
    pub soft_linear: f64,
    /// Quadratic soft joint-limit penalty.
    pub soft_quadratic: f64,
    /// Time constant of the velocity filter, s.
    pub velocity_tau: f64,
    /// MRAC (Eq 8–11) and where Ω goes; `None` is nominal MPC.
    pub mrac: Option<MracSettings<GRUB_PARAMS, 1>>,
    /// θ to start MRAC from.
    pub theta0: SMatrix<f64, GRUB_PARAMS, 1>,
    /// The RLS inertia estimate alongside (`None`: off).
    pub inertia_estimate: Option<InertiaEstimateSettings>,
    /// The solver's budget of working-set changes per step: when it is hit, the step
    /// reports `IterationLimit` and applies its last iterate clipped to the box and
    /// rate window (see `softctl_mpc::ActiveSetSettings::max_iter`).
    pub max_iter: u32,
}

impl Default for GrubMpcSettings {
    /// Nominal MPC on the I = 0.1 kg·m² model at 20 Hz (assumed: the paper gives no
    /// rate; 20 steps then cover 1 s, beyond the 0.28 s pressure lag and the 0.23 s
    /// falling time constant of the loaded link). Weights (assumed, tuned by hand): a 1°
    /// error weighs as much as a 1.3 psi move; valve slew 3 psi per 50 ms tick (60
    /// psi/s; the spool valves and the 1 kHz inner loop are faster, this keeps commands
    /// smooth); soft joint limits at ±120° with an exact penalty; [`CONTROL_HORIZON`]
    /// free moves.
    fn default() -> Self {
        let psi2 = PA_PER_PSI * PA_PER_PSI;
        GrubMpcSettings {
            model: model_with_inertia(0.1),
            dt: 0.05,
            control_horizon: CONTROL_HORIZON,
            q: 500.0,
            r: 1e-3 / psi2,
            r_delta: 0.1 / psi2,
            du_max: 3.0 * PA_PER_PSI,
            soft_linear: 1e4,
            soft_quadratic: 1e2,
            velocity_tau: 0.02,
            mrac: None,
            theta0: SMatrix::zeros(),
            inertia_estimate: None,
            max_iter: ActiveSetSettings::default().max_iter,
        }
    }
}

/// Static stiffness of the Grub's nominal MPC loop against a torque it does not model,
/// N·m/rad: the sag per unmodelled torque (measured: with the controller's model
/// without the tip mass, `grub/wrong_model_nominal`, the 3 lb payload's ≈1.2 N·m at
/// 20° leaves 3.9° = 0.068 rad; assumed the same for other models, since the MPC's
/// weights act on pressures, i.e. torques).
pub const NOMINAL_LOOP_STIFFNESS: f64 = 17.5;

/// Time constant of the Grub's MRAC adaptation loop, s (as King Louie's:
/// [`crate::stacks::king_louie::ADAPTATION_TIME_S`]).
pub const ADAPTATION_TIME_S: f64 = 4.0;

/// Dead band of [`GrubMpcSettings::designed_mrac`], rad (0.3°: 3σ of the default IMU
/// noise, 0.1°; paper A prints 1°).
pub const DESIGNED_DEADBAND: f64 = 0.3 * core::f64::consts::PI / 180.0;

impl GrubMpcSettings {
    /// Paper A's MRAC (Eq 7–13) on this stack with Ω on `path`, gains by design (paper
    /// A tuned Γ by hand and prints none), for the controller's model `model`:
    ///
    /// - **What adapts.** Γ is non-zero on Eq 13's gravity entry `I⁻¹G` and its bias
    ///   entry `1` only: an unknown payload adds a gravity torque (which `I⁻¹G` shapes,
    ///   zero at upright) and a torque offset while the arm is held off upright (the
    ///   bias). Γ on the entries of damping, stiffness and pressures (`a₁ⱼ xⱼ`, up to
    ///   ≈300 rad/s²) acts as state feedback: the earlier uniform Γ = 1e-3 on all six
    ///   made the loop go unstable near Γ = 1e-2 and left 2.67° with the model
    ///   missing the tip mass.
    /// - **How fast.** An acceleration error `δ − Ω` (model units) leaves the nominal
    ///   loop a steady error `e = I (δ − Ω) / κ` with `κ` =
    ///   [`NOMINAL_LOOP_STIFFNESS`]; Eq 10 then gives `Ω̇ = Γ Φ² e`, a lag of time
    ///   constant `τ_a = κ / (I Γ Φ²)`. So `Γ_j = κ / (I τ_a Φ_j²)` with τ_a =
    ///   [`ADAPTATION_TIME_S`], `Φ_bias = 1` and `Φ_gravity = G(20°)/I` (the steps'
    ///   size): 438 and 1.3 for the model without the tip mass (I = 0.01), 44 and 0.24
    ///   for paper A's I = 0.1. With Ω on the input (Eq 12) τ_a is four times longer,
    ///   as on King Louie.
    /// - σ = 0.05, α = 5 1/s (95 % of a step in 0.6 s, about the MPC loop's own
    ///   speed), dead band [`DESIGNED_DEADBAND`].
    ///
    /// `adaptation_time` is τ_a, s ([`ADAPTATION_TIME_S`] by design; Eq 12 uses four
    /// times it).
    pub fn designed_mrac(
        model: &Grub,
        dt: f64,
        path: OmegaPath,
        adaptation_time: f64,
    ) -> MracSettings<GRUB_PARAMS, 1> {
        let inertia = model.inertia();
        let tau = match path {
            OmegaPath::Input => 4.0 * adaptation_time,
            _ => adaptation_time,
        };
        let per = NOMINAL_LOOP_STIFFNESS / (inertia * tau);
        let phi_gravity = model.gravity_torque(20f64.to_radians()) / inertia;
        let mut gamma = SMatrix::<f64, GRUB_PARAMS, 1>::zeros();
        gamma[4] = per / (phi_gravity * phi_gravity);
        gamma[5] = per;
        MracSettings {
            dt,
            alpha: Vector1::new(5.0),
            gamma,
            sigma: SMatrix::repeat(0.05),
            deadband: DESIGNED_DEADBAND,
            path,
            ..MracSettings::default()
        }
    }
}

/// The Grub's MPC stack, nominal or with MRAC (see the module docs).
#[derive(Clone, Debug)]
pub struct GrubMpcStack {
    settings: GrubMpcSettings,
    model: Grub,
    mpc: GrubMpc,
    /// `∫₀ʰ e^{As} ds` of the model, mapping a continuous drift to the discrete one.
    drift_map: SMatrix<f64, 4, 4>,
    mrac: Option<GrubMrac>,
    velocity: VelocityFilter,
    u_prev: Vector2<f64>,
    /// `g` of Eq 12: the input direction that lowers the joint's acceleration.
    input_direction: Vector2<f64>,
    inertia: Option<InertiaEstimate>,
}

fn grub_linear(model: &Grub, h: f64) -> (LinearModel<4, 2, 1>, SMatrix<f64, 4, 4>) {
    let continuous = model.paper_form(&Vector4::zeros());
    let (a_d, drift_map) = expm_and_integral(&continuous.a, h);
    (
        LinearModel {
            a: a_d,
            b: drift_map * continuous.b,
            c: SMatrix::<f64, 1, 4>::new(0.0, 1.0, 0.0, 0.0),
        },
        drift_map,
    )
}

fn input_direction(model: &Grub) -> Vector2<f64> {
    let j = &model.params.joint;
    let i = model.inertia();
    Vector2::new(-i / (2.0 * j.gamma_plus()), i / (2.0 * j.gamma_minus()))
}

/// The QP data of the Grub's MPC as [`GrubMpcStack`] poses it: the model at `q = 0`
/// discretised exactly, the weights, the box, rate and soft joint limits, the scaling
/// (psi), and `∫₀ʰ e^{As} ds`, which maps a continuous drift (gravity, −Ω) to the
/// discrete one. Tests and benchmarks pose the same problem through this.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GrubProblem {
    /// The prediction model.
    pub model: LinearModel<4, 2, 1>,
    /// `∫₀ʰ e^{As} ds` of the model.
    pub drift_map: SMatrix<f64, 4, 4>,
    /// The cost weights.
    pub weights: Weights<2, 1>,
    /// Box, rate and soft output limits.
    pub limits: Limits<2, 1>,
    /// The solver works in psi.
    pub scaling: Scaling<2, 1>,
    /// The MPC's settings.
    pub mpc: MpcSettings,
}

impl GrubProblem {
    /// The problem `settings` pose.
    pub fn new(settings: &GrubMpcSettings) -> Self {
        let model = settings.model;
        let (linear, drift_map) = grub_linear(&model, settings.dt);
        let p_max = model.params.joint.p_max;
        GrubProblem {
            model: linear,
            drift_map,
            weights: Weights::diagonal(
                Vector1::new(settings.q),
                Vector2::repeat(settings.r),
                Vector2::repeat(settings.r_delta),
            ),
            limits: Limits {
                u_min: Vector2::zeros(),
                u_max: Vector2::repeat(p_max),
                du_max: Vector2::repeat(settings.du_max),
                y_min: Vector1::new(-model.params.limit),
                y_max: Vector1::new(model.params.limit),
                soft_linear: settings.soft_linear,
                soft_quadratic: settings.soft_quadratic,
            },
            scaling: Scaling::inputs(PA_PER_PSI),
            mpc: MpcSettings {
                control_horizon: Some(settings.control_horizon),
                solver: ActiveSetSettings::with_max_iter(settings.max_iter),
                ..MpcSettings::default()
            },
        }
    }
}

impl GrubMpcStack {
    /// The stack for `settings`.
    pub fn new(settings: &GrubMpcSettings) -> Result<Self, StackError> {
        let model = settings.model;
        let h = settings.dt;
        let p = GrubProblem::new(settings);
        let drift_map = p.drift_map;
        let mpc = GrubMpc::new(&p.model, &p.weights, &p.limits, &p.scaling, &p.mpc)?;
        let mrac = match &settings.mrac {
            Some(m) => Some(GrubMrac::with_theta(
                MracSettings { dt: h, ..*m },
                settings.theta0,
            )?),
            None => None,
        };
        Ok(GrubMpcStack {
            settings: *settings,
            mpc,
            drift_map,
            mrac,
            velocity: VelocityFilter::new(h, settings.velocity_tau),
            u_prev: Vector2::repeat(BASE_PRESSURE),
            input_direction: input_direction(&model),
            inertia: estimate(&settings.inertia_estimate, h)?,
            model,
        })
    }

    /// The MRAC, if the stack has one.
    pub fn mrac(&self) -> Option<&GrubMrac> {
        self.mrac.as_ref()
    }
}

impl Controller<NY, NU, NR> for GrubMpcStack {
    type Status = GrubStatus;

    fn step(
        &mut self,
        t: f64,
        y: &SVector<f64, NY>,
        r: &dyn Reference<NR>,
    ) -> (SVector<f64, NU>, GrubStatus) {
        let q_goal = r.at(t)[0];
        let x = Vector4::new(self.velocity.update(y[0]), y[0], y[1], y[2]);
        let form = self.model.paper_form(&x);
        let (mut omega, mut q_ref) = (0.0, q_goal);
        let mut drift = form.d;
        if let Some(mrac) = &mut self.mrac {
            let phi = grub_regressor(&form, &x);
            let out = mrac.step(&Vector1::new(q_goal), &Vector1::new(y[0]), &phi);
            omega = out.omega[0];
            q_ref = out.q_ref[0];
            drift[0] += mrac.path().drift_offset(omega);
        }
        let d = self.drift_map * drift;
        // With MRAC the MPC tracks the reference model's q_ref, the trajectory the
        // adaptation error is measured against (paper A: q_ref "smooths out the
        // transition between step changes"); nominal MPC tracks q_goal.
        let step = self.mpc.step(
            &x,
            &self.u_prev,
            Preview::Held(Vector1::new(q_ref)),
            Preview::Held(d),
        );
        let mut u = step.u;
        if let Some(mrac) = &self.mrac {
            let p_max = self.model.params.joint.p_max;
            u = mrac
                .path()
                .adjust_input(&u, omega, &self.input_direction)
                .map(|p| p.clamp(0.0, p_max));
        }
        self.u_prev = u;
        let inertia_estimate = self.inertia.as_mut().map_or(f64::NAN, |e| e.update(y));
        (
            u,
            GrubStatus {
                omega,
                q_ref,
                iterations: step.info.iterations,
                optimal: step.info.status.is_optimal(),
                inertia_estimate,
            },
        )
    }

    fn observe(&mut self, _t: f64, y: &SVector<f64, NY>) {
        if let Some(e) = &mut self.inertia {
            e.update(y);
        }
    }

    fn reset(&mut self) {
        if let Ok(fresh) = GrubMpcStack::new(&self.settings) {
            *self = fresh;
        }
    }

    fn set_model_payload(&mut self, mass: f64) -> bool {
        let mut model = self.model;
        model.params.payload = mass;
        let (linear, drift_map) = grub_linear(&model, self.settings.dt);
        if self.mpc.set_model(&linear).is_err() {
            return false;
        }
        self.model = model;
        self.drift_map = drift_map;
        self.input_direction = input_direction(&model);
        true
    }
}
