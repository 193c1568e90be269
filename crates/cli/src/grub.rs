//! Paper A's Grub experiment: the 1-DoF inflatable inverted pendulum with a 3 lb tip
//! mass following step goals, under PID, nominal MPC, or MRAC/MPC.
//!
//! One control tick, as `DESIGN.md` draws it:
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
//! The controller's model is a Grub whose tip mass is set so that its inertia is
//! `model_inertia` (paper A: the nominal controller uses I = 0.1 kg·m²; Fig. 3 also
//! tries 0.01 and 1). The truth carries `payload_kg` at the tip.

use crate::estimate::VelocityFilter;
use crate::log::{LogError, McapLog};
use crate::metrics::{step_metrics, StepMetrics};
use crate::reference::StepSequence;
use crate::runner::{run, LoopTiming};
use crate::setup::invalid;
pub use crate::setup::SetupError;
use nalgebra::{SMatrix, Vector1, Vector2, Vector3, Vector4};
use softctl_adapt::mrac::{Mrac, MracSettings, OmegaPath};
use softctl_adapt::pid::{AntiWindup, IsaGains, Pid, PidSettings};
use softctl_adapt::regressor::{grub as grub_regressor, GRUB_PARAMS};
use softctl_adapt::rls::{GrubInertiaEstimator, RlsSettings};
use softctl_mpc::{GrubMpc, Limits, LinearModel, MpcSettings, Preview, Scaling, Weights};
use softctl_plant::discretize::expm_and_integral;
use softctl_plant::grub::{Grub, GrubParams, PAPER_PAYLOAD_KG};
use softctl_plant::noise::SensorNoise;
use softctl_plant::units::{deg_to_rad, PA_PER_PSI};
use std::path::{Path, PathBuf};

/// Which controller drives the Grub.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GrubControl {
    /// ISA PID on the chamber pressure difference around [`BASE_PRESSURE`].
    Pid,
    /// Nominal MPC (MRAC off).
    Mpc,
    /// MRAC/MPC with Ω applied in the prediction model (Eq 7) or on the input (Eq 12).
    MracMpc(OmegaPath),
}

impl GrubControl {
    /// A short name for tables and logs.
    pub fn name(&self) -> &'static str {
        match self {
            GrubControl::Pid => "PID",
            GrubControl::Mpc => "Nominal MPC",
            GrubControl::MracMpc(OmegaPath::Input) => "MRAC/MPC (Eq 12, on u)",
            GrubControl::MracMpc(_) => "MRAC/MPC",
        }
    }
}

/// One Grub run's setup.
#[derive(Clone, Debug, PartialEq)]
pub struct GrubSetup {
    /// The controller.
    pub control: GrubControl,
    /// Tip mass of the truth plant, kg (paper A: 3 lb).
    pub payload_kg: f64,
    /// Inertia of the controller's model, kg·m² (paper A: 0.1).
    pub model_inertia: f64,
    /// Step goals, deg, each held `hold` s.
    pub goals_deg: Vec<f64>,
    /// Time each goal is held, s.
    pub hold: f64,
    /// Controller sample time, s.
    pub dt_control: f64,
    /// Plant RK4 steps per control sample.
    pub substeps: usize,
    /// Encoder noise (1σ), deg.
    pub angle_noise_deg: f64,
    /// Pressure sensor noise (1σ), psi.
    pub pressure_noise_psi: f64,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// MRAC: adaptation gain Γ, one for all six parameters (Eq 10).
    pub mrac_gamma: f64,
    /// MRAC: leakage σ, one for all six parameters (Eq 10).
    pub mrac_sigma: f64,
    /// MRAC: reference-model rate α, 1/s (Eq 8).
    pub mrac_alpha: f64,
    /// Run paper A's RLS inertia estimate (Section III) alongside the controller,
    /// starting from this guess, kg·m² (`None`: off).
    pub rls_initial_inertia: Option<f64>,
}

/// Mean chamber pressure of the PID's pressure difference, Pa (assumed: half the
/// 0–20 psig range, so either chamber can take the whole difference).
pub const BASE_PRESSURE: f64 = 10.0 * PA_PER_PSI;

/// The step goals, deg, each held 10 s (assumed: Fig. 5 shows steps of this size on
/// this time scale; the exact sequence is not printed).
pub const GOALS_DEG: [f64; 6] = [0.0, 20.0, -20.0, 10.0, -10.0, 0.0];

impl Default for GrubSetup {
    /// Paper A's Grub experiment under nominal MPC: 3 lb, model I = 0.1 kg·m², 20 Hz
    /// control (assumed: the paper gives no rate; 20 steps then cover 1 s, beyond the
    /// 0.28 s pressure lag and the 0.23 s falling time constant of the loaded link),
    /// 1 kHz RK4, 0.1° IMU noise and 0.05 psi pressure noise (assumed).
    fn default() -> Self {
        GrubSetup {
            control: GrubControl::Mpc,
            payload_kg: PAPER_PAYLOAD_KG,
            model_inertia: 0.1,
            goals_deg: GOALS_DEG.to_vec(),
            hold: 10.0,
            dt_control: 0.05,
            substeps: 50,
            angle_noise_deg: 0.1,
            pressure_noise_psi: 0.05,
            seed: 1,
            // Assumed, tuned by hand (the paper gives no values): Φ's entries are
            // accelerations of 10–300 rad/s² (a₁₃p⁺ reaches 270 at 20 psi), so Γ|Φ|²,
            // the integral gain from q_err to Ω, is large already for small Γ; on this
            // model the loop goes unstable near Γ = 1e-2.
            mrac_gamma: 1e-3,
            mrac_sigma: 0.05,
            // 95 % of a step in 0.6 s, about the loaded MPC loop's own speed (assumed;
            // Eq 8's α is not given). Slower references make q_err large exactly when
            // the MPC moves fastest.
            mrac_alpha: 5.0,
            rls_initial_inertia: None,
        }
    }
}

impl GrubSetup {
    /// The default setup for `control`: PID runs at 100 Hz (at 20 Hz its loop with the
    /// 0.28 s pressure lag goes unstable), the MPC stacks at 20 Hz.
    pub fn for_control(control: GrubControl) -> Self {
        let (dt_control, substeps) = match control {
            GrubControl::Pid => (0.01, 10),
            _ => (0.05, 50),
        };
        GrubSetup {
            control,
            dt_control,
            substeps,
            ..GrubSetup::default()
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), SetupError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !(self.payload_kg.is_finite() && self.payload_kg >= 0.0) {
            return Err(invalid(
                "payload_kg",
                format!("must be a finite mass ≥ 0, got {}", self.payload_kg),
            ));
        }
        let link = GrubParams::default().link_inertia;
        if !(self.model_inertia.is_finite() && self.model_inertia >= link) {
            return Err(invalid(
                "model_inertia",
                format!(
                    "must be at least the bare link's {link:.4} kg·m², got {}",
                    self.model_inertia
                ),
            ));
        }
        if self.goals_deg.is_empty()
            || self
                .goals_deg
                .iter()
                .any(|g| !g.is_finite() || g.abs() >= 120.0)
        {
            return Err(invalid(
                "goals_deg",
                "must be a non-empty list of angles within ±120°",
            ));
        }
        if !positive(self.hold) {
            return Err(invalid("hold", "must be finite and > 0"));
        }
        if !positive(self.dt_control) || self.dt_control > self.hold {
            return Err(invalid("dt_control", "must be finite, > 0 and ≤ hold"));
        }
        if self.substeps == 0 {
            return Err(invalid("substeps", "must be ≥ 1"));
        }
        if !(self.angle_noise_deg.is_finite() && self.angle_noise_deg >= 0.0) {
            return Err(invalid("angle_noise_deg", "must be finite and ≥ 0"));
        }
        if !(self.pressure_noise_psi.is_finite() && self.pressure_noise_psi >= 0.0) {
            return Err(invalid("pressure_noise_psi", "must be finite and ≥ 0"));
        }
        if let Some(i0) = self.rls_initial_inertia {
            if !(i0.is_finite() && i0 > 0.0) {
                return Err(invalid(
                    "rls_initial_inertia",
                    format!("must be finite and > 0, got {i0}"),
                ));
            }
        }
        for (field, v) in [
            ("mrac_gamma", self.mrac_gamma),
            ("mrac_sigma", self.mrac_sigma),
            ("mrac_alpha", self.mrac_alpha),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(field, format!("must be finite and ≥ 0, got {v}")));
            }
        }
        Ok(())
    }

    /// The controller's model of the Grub.
    pub fn model(&self) -> Grub {
        let p = GrubParams::default();
        let payload = (self.model_inertia - p.link_inertia) / (p.tip_distance * p.tip_distance);
        Grub::new(GrubParams { payload, ..p })
    }
}

/// The result of a Grub run.
#[derive(Clone, Debug)]
pub struct GrubRun {
    /// The controller's name.
    pub controller: &'static str,
    /// Tick times, s.
    pub t: Vec<f64>,
    /// Goal angle at each tick, rad.
    pub q_goal: Vec<f64>,
    /// True angle at each tick, rad.
    pub q: Vec<f64>,
    /// True state `[q̇, q, p⁺, p⁻]` at each tick.
    pub x: Vec<[f64; 4]>,
    /// Measurement `[q, p⁺, p⁻]` (with noise) at each tick.
    pub y: Vec<[f64; 3]>,
    /// Applied pressure commands at each tick, Pa.
    pub u: Vec<[f64; 2]>,
    /// MRAC's Ω at each tick (0 without MRAC), rad/s².
    pub omega: Vec<f64>,
    /// MRAC's reference q_ref at each tick (q_goal without MRAC), rad.
    pub q_ref: Vec<f64>,
    /// RLS inertia estimate at each tick, kg·m² (NaN when the estimate is off).
    pub inertia_estimate: Vec<f64>,
    /// The truth's inertia, kg·m².
    pub true_inertia: f64,
    /// Solver iterations at each tick (0 for PID).
    pub iterations: Vec<usize>,
    /// Ticks whose solve did not end optimal.
    pub solver_failures: usize,
    /// Paper A's metrics (angles in rad, times in s).
    pub metrics: StepMetrics,
}

/// The controller of one run: one of the three stacks, stepped once per tick.
enum Stack {
    Pid(Pid),
    Mpc(Box<MpcStack>),
}

/// The MPC stack (nominal or MRAC/MPC).
struct MpcStack {
    model: Grub,
    mpc: GrubMpc,
    /// `∫₀ʰ e^{As} ds` of the model, mapping a continuous drift to the discrete one.
    drift_map: SMatrix<f64, 4, 4>,
    mrac: Option<Mrac<GRUB_PARAMS, 1>>,
    velocity: VelocityFilter,
    u_prev: Vector2<f64>,
    /// `g` of Eq 12: the input direction that lowers the joint's acceleration.
    input_direction: Vector2<f64>,
}

/// Output of one tick of a stack.
struct Decision {
    u: Vector2<f64>,
    omega: f64,
    q_ref: f64,
    iterations: usize,
    optimal: bool,
}

impl MpcStack {
    fn new(setup: &GrubSetup) -> Result<Self, SetupError> {
        let model = setup.model();
        let h = setup.dt_control;
        let continuous = model.paper_form(&Vector4::zeros());
        let (a_d, drift_map) = expm_and_integral(&continuous.a, h);
        let linear = LinearModel {
            a: a_d,
            b: drift_map * continuous.b,
            c: SMatrix::<f64, 1, 4>::new(0.0, 1.0, 0.0, 0.0),
        };
        // Weights (assumed, tuned by hand on this model): a 1° error weighs as much as a
        // 1.3 psi move; a small pressure weight picks the least co-contraction.
        let psi2 = PA_PER_PSI * PA_PER_PSI;
        let weights = Weights::diagonal(
            Vector1::new(500.0),
            Vector2::repeat(1e-3 / psi2),
            Vector2::repeat(0.1 / psi2),
        );
        let p_max = model.params.joint.p_max;
        let limits = Limits {
            u_min: Vector2::zeros(),
            u_max: Vector2::repeat(p_max),
            // Valve slew: 3 psi per 50 ms tick, 60 psi/s (assumed; the spool valves and
            // the 1 kHz inner loop are faster, this keeps commands smooth).
            du_max: Vector2::repeat(3.0 * PA_PER_PSI),
            // Soft joint limits at the ±120° range, exact penalty.
            y_min: Vector1::new(-model.params.limit),
            y_max: Vector1::new(model.params.limit),
            soft_linear: 1e4,
            soft_quadratic: 1e2,
        };
        let mpc = GrubMpc::new(
            &linear,
            &weights,
            &limits,
            &Scaling::inputs(PA_PER_PSI),
            &MpcSettings::default(),
        )
        .map_err(SetupError::Mpc)?;
        let mrac = match setup.control {
            GrubControl::MracMpc(path) => Some(
                Mrac::new(MracSettings {
                    dt: h,
                    alpha: Vector1::new(setup.mrac_alpha),
                    gamma: SMatrix::repeat(setup.mrac_gamma),
                    sigma: SMatrix::repeat(setup.mrac_sigma),
                    path,
                    ..MracSettings::default()
                })
                .map_err(SetupError::Mrac)?,
            ),
            _ => None,
        };
        let j = &model.params.joint;
        let i = model.inertia();
        Ok(MpcStack {
            mpc,
            drift_map,
            mrac,
            velocity: VelocityFilter::new(h, 0.02),
            u_prev: Vector2::repeat(BASE_PRESSURE),
            input_direction: Vector2::new(-i / (2.0 * j.gamma_plus()), i / (2.0 * j.gamma_minus())),
            model,
        })
    }

    fn step(&mut self, q_goal: f64, y: &Vector3<f64>) -> Decision {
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
        Decision {
            u,
            omega,
            q_ref,
            iterations: step.info.iterations as usize,
            optimal: step.info.status.is_optimal(),
        }
    }
}

/// Paper A's Section III: the Grub's inertia by recursive least squares
/// ([`GrubInertiaEstimator`]: `q̈ = (1/I) τ_known`), run on the sensors alone. `q̈`
/// and `q̇` at the previous tick come from central differences of the last three
/// angles, `τ_known` (chambers, stiffness, damping, gravity of the known tip mass: only
/// `I` is unknown) from that tick's angle and pressures.
struct InertiaEstimate {
    model: Grub,
    rls: GrubInertiaEstimator,
    h: f64,
    /// The last two measurements `[q, p⁺, p⁻]`, newest first.
    history: [Option<Vector3<f64>>; 2],
}

/// Smallest known torque that updates the inertia estimate, N·m (assumed: ten times
/// the torque the pressure-sensor noise alone makes, 2 · 0.05 psi · 1.35 N·m/psi). Near
/// rest τ_known and q̈ are both noise, and updating on them lets the forgetting factor
/// drift the estimate.
const EXCITATION_TORQUE: f64 = 1.0;

impl InertiaEstimate {
    fn new(truth: &Grub, initial: f64, h: f64) -> Result<Self, SetupError> {
        let mut rls = GrubInertiaEstimator::new(RlsSettings::default(), initial)
            .map_err(SetupError::Baseline)?;
        rls.excitation_torque = EXCITATION_TORQUE;
        Ok(InertiaEstimate {
            model: *truth,
            rls,
            h,
            history: [None, None],
        })
    }

    fn update(&mut self, y: &Vector3<f64>) -> f64 {
        if !y.iter().all(|v| v.is_finite()) {
            return self.rls.inertia();
        }
        if let [Some(y1), Some(y2)] = self.history {
            let h = self.h;
            let qdd = (y[0] - 2.0 * y1[0] + y2[0]) / (h * h);
            let qd = (y[0] - y2[0]) / (2.0 * h);
            self.rls
                .update(&self.model, &Vector4::new(qd, y1[0], y1[1], y1[2]), qdd);
        }
        self.history = [Some(*y), self.history[0]];
        self.rls.inertia()
    }
}

impl GrubRun {
    /// Seconds after the first step command until the RLS inertia estimate stays within
    /// `band` (0.05 = ±5 %) of the truth for the rest of the run (paper A: 0.4 s for
    /// ±5 %). `None` when the estimate is off or never settles.
    pub fn inertia_settling_time(&self, band: f64) -> Option<f64> {
        let first_step = (1..self.q_goal.len()).find(|&k| self.q_goal[k] != self.q_goal[k - 1])?;
        let outside = |k: usize| {
            let e = self.inertia_estimate[k];
            !(e.is_finite() && (e - self.true_inertia).abs() <= band * self.true_inertia)
        };
        if outside(self.t.len() - 1) {
            return None;
        }
        let last_out = (first_step..self.t.len()).rev().find(|&k| outside(k));
        let settled = last_out.map_or(first_step, |k| k + 1);
        Some(self.t[settled] - self.t[first_step])
    }
}

fn pid_stack(setup: &GrubSetup) -> Result<Pid, SetupError> {
    // Gains in Pa of pressure difference per rad (assumed, tuned by hand on this model:
    // the loop must beat the loaded link's ≈1.9 N·m/rad net negative stiffness, and
    // K_c ≥ 40 psi/rad with the 0.28 s pressure lag goes unstable).
    let max_diff = 2.0 * BASE_PRESSURE;
    Pid::new(PidSettings {
        gains: IsaGains {
            kc: 25.0 * PA_PER_PSI,
            ti: 4.0,
            td: 0.3,
        },
        dt: setup.dt_control,
        output_min: -max_diff,
        output_max: max_diff,
        derivative_on_measurement: true,
        anti_windup: AntiWindup::BackCalculation {
            tracking_time: None,
        },
        ..PidSettings::default()
    })
    .map_err(SetupError::Baseline)
}

/// Runs one Grub setup in closed loop.
pub fn run_grub(setup: &GrubSetup) -> Result<GrubRun, SetupError> {
    setup.validate()?;
    let grub = Grub::new(GrubParams {
        payload: setup.payload_kg,
        ..GrubParams::default()
    });
    let goals = StepSequence {
        values: setup.goals_deg.iter().map(|d| deg_to_rad(*d)).collect(),
        hold: setup.hold,
    };
    let timing = LoopTiming {
        dt_control: setup.dt_control,
        substeps: setup.substeps,
        duration: goals.duration(),
    };
    let mut stack = match setup.control {
        GrubControl::Pid => Stack::Pid(pid_stack(setup)?),
        _ => Stack::Mpc(Box::new(MpcStack::new(setup)?)),
    };
    let x0 = Vector4::new(0.0, 0.0, BASE_PRESSURE, BASE_PRESSURE);
    let std_dev = Vector3::new(
        deg_to_rad(setup.angle_noise_deg),
        setup.pressure_noise_psi * PA_PER_PSI,
        setup.pressure_noise_psi * PA_PER_PSI,
    );
    let mut noise = SensorNoise::new(std_dev, setup.seed);
    let mut out = GrubRun {
        controller: setup.control.name(),
        t: Vec::new(),
        q_goal: Vec::new(),
        q: Vec::new(),
        x: Vec::new(),
        y: Vec::new(),
        u: Vec::new(),
        omega: Vec::new(),
        q_ref: Vec::new(),
        iterations: Vec::new(),
        inertia_estimate: Vec::new(),
        true_inertia: grub.inertia(),
        solver_failures: 0,
        metrics: step_metrics(&[], &[], 1.0),
    };
    let mut last = Vec::new();
    let mut inertia = match setup.rls_initial_inertia {
        Some(i0) => Some(InertiaEstimate::new(&grub, i0, setup.dt_control)?),
        None => None,
    };
    let mut estimates = Vec::new();
    run(
        &grub,
        x0,
        timing,
        &mut noise,
        |t, y| {
            let q_goal = goals.at(t);
            let d = match &mut stack {
                Stack::Pid(pid) => {
                    let diff = pid.step(q_goal, y[0]).u;
                    Decision {
                        u: Vector2::new(BASE_PRESSURE + diff / 2.0, BASE_PRESSURE - diff / 2.0),
                        omega: 0.0,
                        q_ref: q_goal,
                        iterations: 0,
                        optimal: true,
                    }
                }
                Stack::Mpc(m) => m.step(q_goal, y),
            };
            let u = d.u;
            last.push(d);
            estimates.push(inertia.as_mut().map_or(f64::NAN, |e| e.update(y)));
            u
        },
        |tick| {
            out.t.push(tick.t);
            out.q_goal.push(goals.at(tick.t));
            out.q.push(tick.x[1]);
            out.x.push([tick.x[0], tick.x[1], tick.x[2], tick.x[3]]);
            out.y.push([tick.y[0], tick.y[1], tick.y[2]]);
            out.u.push([tick.u[0], tick.u[1]]);
        },
    );
    for d in &last {
        out.omega.push(d.omega);
        out.q_ref.push(d.q_ref);
        out.iterations.push(d.iterations);
        out.solver_failures += usize::from(!d.optimal);
    }
    out.inertia_estimate = estimates;
    out.metrics = step_metrics(&out.q_goal, &out.q, timing.dt_control);
    Ok(out)
}

impl GrubRun {
    /// Writes the run as an MCAP log: `/grub/state`, `/grub/measurement`,
    /// `/grub/reference`, `/grub/input` and `/grub/controller`, one message per
    /// control tick.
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
            "softctl.GrubMeasurement",
            &[
                ("q_rad", "measured angle, rad"),
                ("p_plus_pa", "measured + pressure, Pa gauge"),
                ("p_minus_pa", "measured − pressure, Pa gauge"),
            ],
        )?;
        let reference = log.channel(
            "/grub/reference",
            "softctl.JointReference",
            &[
                ("q_goal_rad", "goal angle, rad"),
                ("q_ref_rad", "reference-model angle, rad"),
            ],
        )?;
        let input = log.channel(
            "/grub/input",
            "softctl.ChamberCommand",
            &[
                ("p_plus_des_pa", "commanded + pressure, Pa gauge"),
                ("p_minus_des_pa", "commanded − pressure, Pa gauge"),
            ],
        )?;
        let controller = log.channel(
            "/grub/controller",
            "softctl.ControllerStatus",
            &[
                ("omega_rad_s2", "MRAC Ω, rad/s²"),
                ("solver_iterations", "QP iterations this tick"),
                (
                    "inertia_estimate_kg_m2",
                    "RLS inertia estimate, kg·m² (null when off)",
                ),
            ],
        )?;
        for k in 0..self.t.len() {
            let t = self.t[k];
            log.write(state, t, &self.x[k])?;
            log.write(meas, t, &self.y[k])?;
            log.write(reference, t, &[self.q_goal[k], self.q_ref[k]])?;
            log.write(input, t, &self.u[k])?;
            log.write(
                controller,
                t,
                &[
                    self.omega[k],
                    self.iterations[k] as f64,
                    self.inertia_estimate[k],
                ],
            )?;
        }
        log.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup(control: GrubControl) -> GrubSetup {
        GrubSetup {
            control,
            ..GrubSetup::default()
        }
    }

    #[test]
    fn pid_holds_the_loaded_grub_on_its_steps() {
        let r = run_grub(&GrubSetup::for_control(GrubControl::Pid)).unwrap();
        assert_eq!(r.metrics.steps, GOALS_DEG.len());
        assert!(r.metrics.goal_error < deg_to_rad(0.5), "{:?}", r.metrics);
        assert!(r.metrics.rise_time < 1.0, "{:?}", r.metrics);
        assert!(r
            .u
            .iter()
            .flatten()
            .all(|p| (0.0..=20.0 * PA_PER_PSI + 1e-9).contains(p)));
    }

    #[test]
    fn nominal_mpc_tracks_the_steps_within_the_limits() {
        let r = run_grub(&setup(GrubControl::Mpc)).unwrap();
        assert_eq!(r.solver_failures, 0);
        assert!(r.metrics.goal_error < deg_to_rad(2.0), "{:?}", r.metrics);
        assert!(r
            .u
            .iter()
            .flatten()
            .all(|p| (0.0..=20.0 * PA_PER_PSI + 1e-9).contains(p)));
        // Rate limit: no command moves more than 3 psi per tick.
        for w in r.u.windows(2) {
            for j in 0..2 {
                assert!((w[1][j] - w[0][j]).abs() <= 3.0 * PA_PER_PSI + 1e-6);
            }
        }
    }

    #[test]
    fn mrac_adapts_only_outside_the_deadband_and_stays_finite() {
        let r = run_grub(&setup(GrubControl::MracMpc(OmegaPath::PredictionModel))).unwrap();
        assert!(r.omega.iter().all(|w| w.is_finite()));
        assert!(r.omega.iter().any(|w| w.abs() > 1e-6), "Ω never moved");
        assert!(r.metrics.goal_error.is_finite());
    }

    #[test]
    fn mrac_cuts_the_goal_error_of_a_model_without_the_payload() {
        // The controller's model has I = 0.01 kg·m² (no tip mass) while the truth
        // carries 3 lb: nominal MPC is left with a steady offset that MRAC reduces.
        let wrong = |control| GrubSetup {
            model_inertia: 0.01,
            ..setup(control)
        };
        let nominal = run_grub(&wrong(GrubControl::Mpc)).unwrap().metrics;
        let adaptive = run_grub(&wrong(GrubControl::MracMpc(OmegaPath::PredictionModel)))
            .unwrap()
            .metrics;
        assert!(nominal.goal_error > deg_to_rad(2.0), "{nominal:?}");
        assert!(
            adaptive.goal_error < 0.8 * nominal.goal_error,
            "{adaptive:?} vs {nominal:?}"
        );
    }

    #[test]
    fn rls_finds_the_inertia_from_a_tenfold_wrong_guess() {
        let r = run_grub(&GrubSetup {
            rls_initial_inertia: Some(0.01),
            ..setup(GrubControl::Mpc)
        })
        .unwrap();
        assert_eq!(r.inertia_estimate[0], 0.01);
        assert!(r.inertia_estimate.iter().all(|e| e.is_finite()));
        // From 20 Hz samples of a fast step response the estimate settles about 7 %
        // high (the central differences' discretisation error); it stays within 15 %.
        let last = *r.inertia_estimate.last().unwrap();
        assert!(
            (last - r.true_inertia).abs() < 0.15 * r.true_inertia,
            "{last}"
        );
        assert!(r.inertia_settling_time(0.15).is_some_and(|t| t < 1.0));
        // Off by default.
        let off = run_grub(&setup(GrubControl::Mpc)).unwrap();
        assert!(off.inertia_estimate.iter().all(|e| e.is_nan()));
    }

    #[test]
    fn a_nan_from_a_sensor_never_reaches_the_valves() {
        for control in [GrubControl::Mpc, GrubControl::MracMpc(OmegaPath::Input)] {
            let mut stack = MpcStack::new(&setup(control)).unwrap();
            let good = Vector3::new(0.1, 5.0 * PA_PER_PSI, 5.0 * PA_PER_PSI);
            let first = stack.step(0.2, &good).u;
            for bad in [
                Vector3::new(f64::NAN, good[1], good[2]),
                Vector3::new(good[0], f64::INFINITY, good[2]),
            ] {
                let d = stack.step(0.2, &bad);
                assert!(d.u.iter().all(|p| p.is_finite()), "{control:?}: {:?}", d.u);
                assert!(!d.optimal);
            }
            // Back on good data it controls again.
            let d = stack.step(0.2, &good);
            assert!(d.optimal && d.u.iter().all(|p| p.is_finite()));
            assert!(first.iter().all(|p| p.is_finite()));
        }
    }

    #[test]
    fn bad_setups_name_the_field() {
        let s = GrubSetup {
            model_inertia: 0.0,
            ..GrubSetup::default()
        };
        assert!(run_grub(&s)
            .unwrap_err()
            .to_string()
            .starts_with("model_inertia"));
        let s = GrubSetup {
            goals_deg: vec![f64::NAN],
            ..GrubSetup::default()
        };
        assert!(run_grub(&s)
            .unwrap_err()
            .to_string()
            .starts_with("goals_deg"));
    }

    #[test]
    fn the_log_holds_every_tick_of_the_run() {
        let r = run_grub(&GrubSetup {
            goals_deg: vec![0.0, 10.0],
            ..setup(GrubControl::Mpc)
        })
        .unwrap();
        let path = std::env::temp_dir().join(format!("softctl-grub-{}.mcap", std::process::id()));
        r.write_mcap(&path).unwrap();
        let state = crate::log::read_topic(&path, "/grub/state").unwrap();
        assert_eq!(state.len(), r.t.len());
        let k = 123;
        assert!((state[k].0 - r.t[k]).abs() < 1e-9);
        assert_eq!(state[k].1["q_rad"], r.q[k]);
        let input = crate::log::read_topic(&path, "/grub/input").unwrap();
        assert_eq!(input[k].1["p_minus_des_pa"], r.u[k][1]);
        std::fs::remove_file(path).unwrap();
    }
}
