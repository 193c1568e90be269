//! Scenario files: one closed-loop experiment as data.
//!
//! A scenario names the robot, the truth plant's parameters and — separately — the
//! controller's model (a mismatch between the two is what adaptive control exists
//! for), payload events, sensor noise and its seed, the controller and all its
//! settings, the reference, the rates, the duration and the log. Every key is
//! documented in `scenarios/README.md`; unknown keys are rejected.
//!
//! Values carry their unit in the key (`payload_kg`, `goals_deg`, `du_max_psi`);
//! inside, everything is SI. A key left out takes the default the shipped experiments
//! use, documented with its source where the robot's module builds it.
//!
//! A mistake is reported with the file, the line and the key
//! ([`ScenarioError::Invalid`]): TOML syntax and type errors by the parser's spans,
//! range errors found when the scenario is built by the key's position in the file.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::{Path, PathBuf};

/// The robots a scenario can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RobotKind {
    /// Paper A's 1-DoF Grub.
    Grub,
    /// Paper A's 4-DoF King Louie arm.
    KingLouie,
    /// Paper B's compliant ankle rehabilitation robot.
    Carr,
}

impl RobotKind {
    /// The name used in files and topics (`grub`, `king-louie`, `carr`).
    pub fn name(self) -> &'static str {
        match self {
            RobotKind::Grub => "grub",
            RobotKind::KingLouie => "king-louie",
            RobotKind::Carr => "carr",
        }
    }
}

/// A closed-loop experiment (see the module docs and `scenarios/README.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name (default: the file's stem); names the log.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// What the experiment is, with its source.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// The robot.
    pub robot: RobotKind,
    /// Seed of the sensor noise.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Length of the run, s (default: the reference's length).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
    /// Controller and plant rates.
    #[serde(default, skip_serializing_if = "Rates::is_empty")]
    pub rates: Rates,
    /// The truth plant's parameters.
    #[serde(default, skip_serializing_if = "PlantSection::is_empty")]
    pub plant: PlantSection,
    /// The controller's model of the plant.
    #[serde(default, skip_serializing_if = "ModelSection::is_empty")]
    pub model: ModelSection,
    /// Sensor noise.
    #[serde(default, skip_serializing_if = "NoiseSection::is_empty")]
    pub noise: NoiseSection,
    /// Payload changes during the run, in time order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<PayloadEvent>,
    /// The controller and its settings.
    pub controller: ControllerSection,
    /// The reference the controller tracks.
    pub reference: ReferenceSection,
    /// Where the metrics are taken.
    #[serde(default, skip_serializing_if = "MetricsSection::is_empty")]
    pub metrics: MetricsSection,
    /// The run's log.
    #[serde(default, skip_serializing_if = "LogSection::is_empty")]
    pub log: LogSection,
}

fn default_seed() -> u64 {
    1
}

/// `#[serde(default)]` sections are left out of a written file when empty.
macro_rules! is_empty_section {
    ($t:ty) => {
        impl $t {
            /// Whether every key is left out.
            pub fn is_empty(&self) -> bool {
                *self == <$t>::default()
            }
        }
    };
}

/// Controller and plant rates.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rates {
    /// Controller sample time, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub control_dt_s: Option<f64>,
    /// Plant RK4 step, s; must divide the controller's sample time (default 0.001).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant_dt_s: Option<f64>,
    /// Sensor sample time, s: a whole number of plant steps dividing the controller's
    /// sample time (default: the controller's; only the Grub's RLS estimate reads the
    /// samples between ticks).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_dt_s: Option<f64>,
}
is_empty_section!(Rates);

/// The truth plant's parameters (each robot takes the keys that apply to it).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    /// Payload at the start, kg (Grub: at the tip; King Louie: in the gripper).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload_kg: Option<f64>,
    /// Payload at the start, lb (instead of `payload_kg`; paper A gives lb).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload_lb: Option<f64>,
    /// Grub: joint stiffness K_p, N·m/rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stiffness_nm_per_rad: Option<f64>,
    /// Grub: link mass, kg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link_mass_kg: Option<f64>,
    /// Grub: tip distance l, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tip_distance_m: Option<f64>,
    /// CARR: regulator and muscle-volume lag, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub regulator_tau_s: Option<f64>,
    /// CARR: linkage stiffness, N·m/rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub linkage_stiffness_nm_per_rad: Option<f64>,
    /// CARR: viscous damping, N·m·s/rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_nms_per_rad: Option<f64>,
    /// CARR: footplate inertia about both axes, kg·m².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub footplate_inertia_kg_m2: Option<f64>,
    /// Coulomb friction torque, N·m (Grub, King Louie: of each joint; CARR).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction_nm: Option<f64>,
    /// Grub, King Louie: the truth's joint stiffness over the model's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stiffness_scale: Option<f64>,
    /// Grub, King Louie: the truth's chamber torque constants over the model's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque_gain_scale: Option<f64>,
}
is_empty_section!(PlantSection);

/// The controller's model of the plant.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSection {
    /// Payload the controller believes in, kg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload_kg: Option<f64>,
    /// Payload the controller believes in, lb.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload_lb: Option<f64>,
    /// Grub: the model's inertia, kg·m² (paper A: 0.1; Fig. 3 also 0.01 and 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertia_kg_m2: Option<f64>,
    /// Grub: the model's inertia from the final RLS estimate of another scenario's run
    /// (paper A Fig. 3's "RLS-estimated" model), relative to this file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertia_from: Option<PathBuf>,
}
is_empty_section!(ModelSection);

/// Sensor noise (1σ, Gaussian, seeded by the scenario's `seed`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSection {
    /// Joint angle sensors (IMU, motion trackers), deg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_deg: Option<f64>,
    /// Chamber pressure sensors, psi.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pressure_psi: Option<f64>,
    /// CARR encoders, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoder_rad: Option<f64>,
}
is_empty_section!(NoiseSection);

/// A payload change.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PayloadEvent {
    /// When, s: applied at the first control tick at or after it.
    pub t_s: f64,
    /// The payload from then on, kg (0 removes it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload_kg: Option<f64>,
    /// The payload from then on, lb.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload_lb: Option<f64>,
    /// Whether the controller's model is told (default: unknown to it).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub known: bool,
}

/// The controllers, across robots (each robot takes its own).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// Grub, CARR: ISA PID.
    Pid,
    /// Grub: nominal MPC.
    Mpc,
    /// Grub, King Louie: MRAC/MPC with Ω in the prediction model (paper A Eq 7).
    MracMpc,
    /// Grub, King Louie: MRAC with Ω subtracted from the MPC's input (paper A Eq 12).
    MracInput,
    /// King Louie: paper A's Coupling-Torque MPC (Eq 6), no integral action.
    PaperNominal,
    /// King Louie: Coupling-Torque MPC with the offset-free disturbance estimate.
    Nominal,
    /// CARR: PID with paper B's printed gains read in seconds.
    PidPaperGains,
    /// CARR: P-type ILC (paper B Eq 13), p = 20.
    Ilc,
    /// CARR: P-type ILC with p retuned for the simulated plant.
    IlcRetuned,
    /// CARR: MPC per muscle, one Eq 8 model for all four.
    MpcSingle,
    /// CARR: MPC per muscle, upper model for PAMs 1–2, lower for 3–4.
    MpcDual,
}

impl ControllerKind {
    /// The name used in files.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Pid => "pid",
            ControllerKind::Mpc => "mpc",
            ControllerKind::MracMpc => "mrac-mpc",
            ControllerKind::MracInput => "mrac-input",
            ControllerKind::PaperNominal => "paper-nominal",
            ControllerKind::Nominal => "nominal",
            ControllerKind::PidPaperGains => "pid-paper-gains",
            ControllerKind::Ilc => "ilc",
            ControllerKind::IlcRetuned => "ilc-retuned",
            ControllerKind::MpcSingle => "mpc-single",
            ControllerKind::MpcDual => "mpc-dual",
        }
    }
}

/// The controller and its settings; each sub-table is optional and defaults to the
/// shipped tuning.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSection {
    /// Which controller.
    pub kind: ControllerKind,
    /// MPC weights, horizons and limits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mpc: Option<MpcSection>,
    /// MRAC (paper A Eq 8–14).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mrac: Option<MracSection>,
    /// PID gains.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pid: Option<PidSection>,
    /// ILC learning gain.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ilc: Option<IlcSection>,
    /// Grub: paper A's RLS inertia estimate alongside the controller.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rls: Option<RlsSection>,
    /// State and disturbance estimates.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimate: Option<EstimateSection>,
    /// CARR: where the MPCs' Eq 8 models come from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub models: Option<ModelsSection>,
}

/// How King Louie is split into joint models.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Split {
    /// Paper A's blocks of `A(x)`.
    Blocks,
    /// The torque-level split.
    Torque,
    /// The torque-level split with the other joints' accelerations zero.
    QuasiStatic,
    /// `QuasiStatic` with each joint's own gravity linearised in its own angle.
    Linearised,
}

/// MPC settings.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcSection {
    /// Prediction horizon N, samples (fixed per robot by the build: Grub 20, King
    /// Louie 150, CARR 10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon: Option<usize>,
    /// Free moves N_u ≤ N (held after).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub control_horizon: Option<usize>,
    /// Output-error weight per step (Grub, King Louie: 1/rad²; CARR: per scaled unit²).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q: Option<f64>,
    /// King Louie: terminal angle-error weight, 1/rad².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_terminal: Option<f64>,
    /// Grub, King Louie: pressure weight, 1/psi².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r_per_psi2: Option<f64>,
    /// Grub, King Louie: pressure-move weight, 1/psi².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r_delta_per_psi2: Option<f64>,
    /// CARR: input-move weight r (paper B Eq 11), 1/V².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r: Option<f64>,
    /// Grub, King Louie: largest pressure-command change per tick, psi.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub du_max_psi: Option<f64>,
    /// Grub: soft joint-limit penalty, linear (exact L1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub soft_linear: Option<f64>,
    /// Grub: soft joint-limit penalty, quadratic.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub soft_quadratic: Option<f64>,
    /// King Louie: the Coupling-Torque split.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub split: Option<Split>,
    /// The solver's budget of working-set changes per step (default 500).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_iter: Option<u32>,
    /// King Louie: re-condense a joint only when its discrete model moved by more than
    /// this, relative (default 0: every tick).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recondense_tolerance: Option<f64>,
}

/// An adaptation gain: one for every parameter, one per parameter (every link alike),
/// or one row of parameters per link.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Gain {
    /// The same for every parameter and link.
    All(f64),
    /// One per parameter, the same for every link.
    PerParameter(Vec<f64>),
    /// One row of parameters per link.
    PerLink(Vec<Vec<f64>>),
}

/// MRAC settings (paper A Eq 8–11).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MracSection {
    /// Reference-model rate α (Eq 8), 1/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha_per_s: Option<f64>,
    /// Adaptation gain Γ (Eq 10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gamma: Option<Gain>,
    /// Time constant of the adaptation loop the designed Γ is sized for, s (instead of
    /// `gamma`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adaptation_time_s: Option<f64>,
    /// Leakage σ (Eq 10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma: Option<Gain>,
    /// Dead band on |q_err| below which θ is held, deg (paper A: 1°).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deadband_deg: Option<f64>,
    /// `q_ref = q_goal` (paper A for sine goals) instead of the reference model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub follow_goal: Option<bool>,
    /// King Louie: the model Eq 14 reads its entries from: `"paper"` (the arm's Eq 1
    /// form), `"split"` (the MPC's own split, link 4's own gravity) or `"gravity"`
    /// (the split's gravity alone; default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub regressor: Option<RegressorChoice>,
    /// θ₀ inline, one row of parameters per link.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta0: Option<Vec<Vec<f64>>>,
    /// θ₀ from a θ file (JSON, as `log.theta_out` writes), relative to this file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta0_file: Option<PathBuf>,
    /// θ₀ from the end of another scenario's run (e.g. θ_{m=0} from a no-load run),
    /// relative to this file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta0_from: Option<PathBuf>,
}

/// The model King Louie's MRAC regressor reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RegressorChoice {
    /// Paper A's Eq 14 on the full Eq 1 form.
    Paper,
    /// Eq 14 on the MPC's Coupling-Torque split, link 4's own gravity entry.
    Split,
    /// As `Split`, the gravity entries the gravity torque alone (no Coriolis part).
    Gravity,
}

/// PID gains (ISA form `K_c (e + 1/T_i ∫e + T_d ė)`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidSection {
    /// Grub: proportional gain, psi of pressure difference per rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kc_psi_per_rad: Option<f64>,
    /// CARR: proportional gain, V per scaled length unit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kc: Option<f64>,
    /// Integral time, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ti_s: Option<f64>,
    /// Derivative time, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub td_s: Option<f64>,
    /// CARR: IMC closed-loop time constant λ of the retuned PID, s (when no gains are
    /// given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lambda_s: Option<f64>,
}

/// ILC settings.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IlcSection {
    /// Learning gain p, V per scaled length unit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gain: Option<f64>,
}

/// Paper A's RLS inertia estimate (Grub).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RlsSection {
    /// Initial guess, kg·m².
    pub initial_inertia_kg_m2: f64,
}

/// State and disturbance estimates.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimateSection {
    /// Time constant of the joint-velocity filter, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_tau_s: Option<f64>,
    /// King Louie: gain L of the offset-free acceleration-bias estimate, 0–1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disturbance_gain: Option<f64>,
}

/// Where the CARR MPCs' Eq 8 models come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModelSource {
    /// Identified by PSO on the simulated CARR (paper B's method).
    #[default]
    Identified,
    /// Table 2's values, identified on the hardware.
    Table2,
    /// Given inline (`single`, `upper`, `lower`).
    Given,
}

/// The swarm's budget.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Budget {
    /// Paper B's swarm: W = 0.9, C₁ = C₂ = 2, 50 particles × 20 iterations.
    Paper,
    /// Paper B's coefficients, 100 particles × 200 iterations.
    Large,
    /// Constriction coefficients, 50 particles × 300 iterations (default; converges).
    #[default]
    Converging,
}

/// CARR: the Eq 8 models.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelsSection {
    /// Where they come from.
    #[serde(default)]
    pub source: ModelSource,
    /// The swarm's budget (identified).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub budget: Option<Budget>,
    /// Seed of the swarm (identified).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub swarm_seed: Option<u64>,
    /// `[P₁, P₂, P₃]` of the single model (given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub single: Option<[f64; 3]>,
    /// `[P₁, P₂, P₃]` of the upper pair's model (given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upper: Option<[f64; 3]>,
    /// `[P₁, P₂, P₃]` of the lower pair's model (given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower: Option<[f64; 3]>,
}

/// Reference waveforms.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReferenceKind {
    /// Piecewise-constant goals.
    Steps,
    /// A sine per channel.
    Sine,
    /// One of paper B's Table 3 experiments.
    Table3,
}

/// Paper B's Table 3 experiments.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Experiment {
    /// θ_x: 0.05 Hz, 0.2 rad; θ_y held at 0.
    XAxis,
    /// θ_y: 0.05 Hz, 0.2 rad; θ_x held at 0.
    YAxis,
    /// Both at 0.05 Hz, 0.1 rad.
    XAndY,
    /// θ_x: 0.1 Hz, 0.1 rad; θ_y: 0.05 Hz, 0.1 rad.
    RapidX,
    /// θ_x: 0.05 Hz, 0.1 rad; θ_y: 0.1 Hz, 0.1 rad (Table 3 prints 1 Hz; 0.1 Hz is
    /// taken, assumed: it mirrors Rapid X).
    RapidY,
}

impl Experiment {
    /// Table 3's order.
    pub const ALL: [Experiment; 5] = [
        Experiment::XAxis,
        Experiment::YAxis,
        Experiment::XAndY,
        Experiment::RapidX,
        Experiment::RapidY,
    ];

    /// Table 3's name.
    pub fn name(self) -> &'static str {
        match self {
            Experiment::XAxis => "X axis",
            Experiment::YAxis => "Y axis",
            Experiment::XAndY => "X and Y axes",
            Experiment::RapidX => "Rapid X axis",
            Experiment::RapidY => "Rapid Y axis",
        }
    }

    /// `(x_freq_hz, x_amp_rad, y_freq_hz, y_amp_rad)` (Table 3; amplitudes read as rad).
    pub fn waves(self) -> (f64, f64, f64, f64) {
        match self {
            Experiment::XAxis => (0.05, 0.2, 0.0, 0.0),
            Experiment::YAxis => (0.0, 0.0, 0.05, 0.2),
            Experiment::XAndY => (0.05, 0.1, 0.05, 0.1),
            Experiment::RapidX => (0.1, 0.1, 0.05, 0.1),
            Experiment::RapidY => (0.05, 0.1, 0.1, 0.1),
        }
    }

    /// Whether the paper runs it for 10 wavelengths instead of 5.
    pub fn is_rapid(self) -> bool {
        matches!(self, Experiment::RapidX | Experiment::RapidY)
    }

    /// One wavelength, s: the period of the faster axis (paper B: ILC iterations are "a
    /// single wavelength of the input").
    pub fn wavelength(self) -> f64 {
        let (fx, _, fy, _) = self.waves();
        1.0 / fx.max(fy)
    }

    /// Wavelengths the MPC and PID run (5, or 10 for the rapid ones; paper B).
    pub fn wavelengths(self) -> usize {
        if self.is_rapid() {
            10
        } else {
            5
        }
    }

    /// Wavelengths the ILC runs first, only learning, and leaves out of the metrics
    /// (1, or 2 for the rapid ones; paper B).
    pub fn ilc_learning_wavelengths(self) -> usize {
        if self.is_rapid() {
            2
        } else {
            1
        }
    }
}

/// One row of step goals: a number for one channel, a list for several.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum GoalRow {
    /// One channel.
    One(f64),
    /// Several channels.
    Many(Vec<f64>),
}

/// The reference.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSection {
    /// The waveform.
    pub kind: ReferenceKind,
    /// Steps: the goals, deg, one row per step (a number per row for the Grub, three
    /// for King Louie's links 2–4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goals_deg: Option<Vec<GoalRow>>,
    /// Steps: time each row is held, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hold_s: Option<f64>,
    /// Sine: amplitude per channel, deg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude_deg: Option<Vec<f64>>,
    /// Sine: frequency, Hz.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frequency_hz: Option<f64>,
    /// Table 3: the experiment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub experiment: Option<Experiment>,
    /// Table 3: wavelengths to run (default: paper B's, plus the ILC's learning ones).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wavelengths: Option<usize>,
}

/// Where the metrics are taken.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricsSection {
    /// Metrics from this time on, s (default 0; CARR ILC: after its learning
    /// wavelengths).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_s: Option<f64>,
}
is_empty_section!(MetricsSection);

/// The run's log.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogSection {
    /// Write an MCAP log (default true).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mcap: Option<bool>,
    /// The log's path (default `runs/<name>.mcap`, or `<dir>/<name>.mcap` with `-o`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<PathBuf>,
    /// Write MRAC's final θ to this JSON file (readable by `theta0_file`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta_out: Option<PathBuf>,
}
is_empty_section!(LogSection);

/// A key that is out of range or does not fit, found when the scenario is built:
/// the key's dotted path (`controller.mrac.gamma`, `events[1].t_s`) and what is wrong.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FieldError {
    /// The key's path.
    pub key: String,
    /// What is wrong.
    pub message: String,
}

impl FieldError {
    /// A [`FieldError`] for `key`.
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        FieldError {
            key: key.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for FieldError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.key, self.message)
    }
}

/// Why a scenario cannot be read or built.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A key is malformed, unknown, of the wrong type, out of range, or does not fit.
    #[error("{}", invalid_message(.file, *.line, .key, .message))]
    Invalid {
        /// The file (or `<string>`).
        file: String,
        /// The line of the key, 1-based, where it is in the file.
        line: Option<usize>,
        /// The key's dotted path (empty for a syntax error).
        key: String,
        /// What is wrong.
        message: String,
    },
}

fn invalid_message(file: &str, line: Option<usize>, key: &str, message: &str) -> String {
    let at = match line {
        Some(l) => format!("{file}:{l}"),
        None => file.to_string(),
    };
    if key.is_empty() {
        format!("{at}: {message}")
    } else {
        format!("{at}: {key}: {message}")
    }
}

/// A `--set key.path=value` override.
#[derive(Clone, Debug, PartialEq)]
pub struct Override {
    /// The dotted key path.
    pub key: String,
    /// The value, as TOML (a bare word that is not TOML is taken as a string).
    pub value: toml::Value,
}

impl std::str::FromStr for Override {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let (key, value) = s
            .split_once('=')
            .ok_or_else(|| format!("`{s}`: expected key.path=value"))?;
        let key = key.trim();
        if key.is_empty() || key.split('.').any(|k| k.trim().is_empty()) {
            return Err(format!("`{s}`: the key is empty"));
        }
        let value = value.trim();
        let parsed = toml::from_str::<toml::Table>(&format!("v = {value}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(value.to_string()));
        Ok(Override {
            key: key.to_string(),
            value: parsed,
        })
    }
}

/// A scenario with where it came from, so that its errors can name the file, the line
/// and the key, and its relative paths resolve against its folder.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioFile {
    /// The scenario.
    pub scenario: Scenario,
    /// The file it was read from (`None` for a string).
    pub path: Option<PathBuf>,
    /// The text it was parsed from (`None` if built in code).
    pub text: Option<String>,
    /// Keys set on the command line.
    pub overrides: Vec<String>,
}

impl ScenarioFile {
    /// Reads and parses the scenario at `path`, applying `overrides`.
    pub fn load(path: impl AsRef<Path>, overrides: &[Override]) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(source) => match crate::shipped::find(&path.to_string_lossy()) {
                // Not a file here, but a shipped scenario: its embedded text.
                Some((_, text)) if source.kind() == std::io::ErrorKind::NotFound => {
                    text.to_string()
                }
                _ => {
                    return Err(ScenarioError::Io {
                        file: path.display().to_string(),
                        source,
                    })
                }
            },
        };
        let mut file = Self::parse(&text, overrides).map_err(|e| e.in_file(path))?;
        file.path = Some(path.to_path_buf());
        if file.scenario.name.is_none() {
            file.scenario.name = path.file_stem().map(|s| s.to_string_lossy().into_owned());
        }
        Ok(file)
    }

    /// Parses scenario text (errors name the file `<string>`).
    pub fn parse(text: &str, overrides: &[Override]) -> Result<Self, ScenarioError> {
        let scenario = if overrides.is_empty() {
            toml::from_str::<Scenario>(text).map_err(|e| toml_error(text, &e))?
        } else {
            let mut table: toml::Table = toml::from_str(text).map_err(|e| toml_error(text, &e))?;
            for o in overrides {
                apply_override(&mut table, o)?;
            }
            match toml::Value::Table(table).try_into::<Scenario>() {
                Ok(s) => s,
                Err(e) => return Err(override_error(text, overrides, &e)),
            }
        };
        Ok(ScenarioFile {
            scenario,
            path: None,
            text: Some(text.to_string()),
            overrides: overrides.iter().map(|o| o.key.clone()).collect(),
        })
    }

    /// A scenario built in code.
    pub fn from_scenario(scenario: Scenario) -> Self {
        ScenarioFile {
            scenario,
            path: None,
            text: None,
            overrides: Vec::new(),
        }
    }

    /// The scenario's name (its `name`, else `scenario`).
    pub fn name(&self) -> &str {
        self.scenario.name.as_deref().unwrap_or("scenario")
    }

    /// The file name errors are reported against.
    pub fn file_name(&self) -> String {
        self.path
            .as_ref()
            .map_or_else(|| "<string>".to_string(), |p| p.display().to_string())
    }

    /// `path` relative to the scenario's folder (as written if absolute or if the
    /// scenario has no file).
    pub fn resolve(&self, path: &Path) -> PathBuf {
        match self.path.as_ref().and_then(|p| p.parent()) {
            Some(dir) if path.is_relative() => dir.join(path),
            _ => path.to_path_buf(),
        }
    }

    /// `error` with the file and the line of its key.
    pub fn locate(&self, error: FieldError) -> ScenarioError {
        let from_cli = self
            .overrides
            .iter()
            .any(|k| error.key == *k || error.key.starts_with(&format!("{k}.")));
        let line = if from_cli {
            None
        } else {
            self.text
                .as_deref()
                .and_then(|t| line_of_key(t, &error.key))
        };
        ScenarioError::Invalid {
            file: self.file_name(),
            line,
            key: error.key,
            message: if from_cli {
                format!("{} (set by --set or a sweep)", error.message)
            } else {
                error.message
            },
        }
    }

    /// The scenario as TOML text (read back by [`ScenarioFile::parse`] to the same
    /// scenario).
    pub fn to_toml(&self) -> String {
        toml::to_string(&self.scenario).expect("a scenario always serialises to TOML")
    }
}

impl ScenarioError {
    /// The same error reported against `path`.
    fn in_file(self, path: &Path) -> Self {
        match self {
            ScenarioError::Invalid {
                line, key, message, ..
            } => ScenarioError::Invalid {
                file: path.display().to_string(),
                line,
                key,
                message,
            },
            other => other,
        }
    }
}

fn apply_override(table: &mut toml::Table, o: &Override) -> Result<(), ScenarioError> {
    let bad = |message: String| ScenarioError::Invalid {
        file: "<string>".into(),
        line: None,
        key: o.key.clone(),
        message,
    };
    let parts: Vec<&str> = o.key.split('.').map(str::trim).collect();
    let (last, parents) = parts.split_last().expect("keys are non-empty");
    let mut t = table;
    for p in parents {
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry
            .as_table_mut()
            .ok_or_else(|| bad(format!("--set: `{p}` is not a table")))?;
    }
    t.insert(last.to_string(), o.value.clone());
    Ok(())
}

/// 1-based line of byte `offset` in `text`.
fn line_at(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// A parse or type error with its line and the key it is at.
/// The error of a scenario that fails only with its overrides: the base text's own
/// error (with its line) if the base is wrong, else the first override after which the
/// scenario no longer reads, named by its key.
fn override_error(text: &str, overrides: &[Override], e: &toml::de::Error) -> ScenarioError {
    if let Err(base) = toml::from_str::<Scenario>(text) {
        return toml_error(text, &base);
    }
    let mut table: toml::Table = match toml::from_str(text) {
        Ok(t) => t,
        Err(base) => return toml_error(text, &base),
    };
    for o in overrides {
        if apply_override(&mut table, o).is_err() {
            break;
        }
        if let Err(err) = toml::Value::Table(table.clone()).try_into::<Scenario>() {
            return ScenarioError::Invalid {
                file: "<string>".into(),
                line: None,
                key: o.key.clone(),
                message: format!("{} (from --set): {}", o.value, err.message()),
            };
        }
    }
    ScenarioError::Invalid {
        file: "<string>".into(),
        line: None,
        key: String::new(),
        message: format!("{} (with --set overrides)", e.message()),
    }
}

fn toml_error(text: &str, e: &toml::de::Error) -> ScenarioError {
    let (line, key) = match e.span() {
        Some(span) => (
            Some(line_at(text, span.start)),
            key_at(text, span.start).unwrap_or_default(),
        ),
        None => (None, String::new()),
    };
    ScenarioError::Invalid {
        file: "<string>".into(),
        line,
        key,
        message: e.message().trim().to_string(),
    }
}

/// The dotted path of the deepest key whose name or value holds byte `offset`.
fn key_at(text: &str, offset: usize) -> Option<String> {
    use toml::de::{DeTable, DeValue};
    fn walk_value(v: &toml::Spanned<DeValue<'_>>, offset: usize, path: &str) -> Option<String> {
        match v.get_ref() {
            DeValue::Table(t) => walk_table(t, offset, path),
            DeValue::Array(a) => a.iter().enumerate().find_map(|(i, item)| {
                item.span()
                    .contains(&offset)
                    .then(|| {
                        let p = format!("{path}[{i}]");
                        walk_value(item, offset, &p).or(Some(p))
                    })
                    .flatten()
            }),
            _ => None,
        }
    }
    fn walk_table(t: &DeTable<'_>, offset: usize, path: &str) -> Option<String> {
        for (k, v) in t.iter() {
            let p = if path.is_empty() {
                k.get_ref().to_string()
            } else {
                format!("{path}.{}", k.get_ref())
            };
            if k.span().contains(&offset) {
                return Some(p);
            }
            if let Some(deeper) = walk_value(v, offset, &p) {
                return Some(deeper);
            }
            if v.span().contains(&offset) {
                return Some(p);
            }
        }
        None
    }
    let doc = DeTable::parse(text).ok()?;
    walk_table(doc.get_ref(), offset, "")
}

/// 1-based line of the key at dotted `path` (`a.b[2].c`); for a key that is not in the
/// file, the line of its nearest enclosing key that is.
fn line_of_key(text: &str, path: &str) -> Option<usize> {
    use toml::de::{DeTable, DeValue};
    let doc = DeTable::parse(text).ok()?;
    let mut table: &DeTable<'_> = doc.get_ref();
    let mut found: Option<usize> = None;
    for part in path.split('.') {
        let (name, index) = match part.split_once('[') {
            Some((n, rest)) => (n, rest.trim_end_matches(']').parse::<usize>().ok()),
            None => (part, None),
        };
        let Some((k, v)) = table.get_key_value(name) else {
            return found;
        };
        found = Some(line_at(text, k.span().start));
        let mut value = v;
        if let Some(i) = index {
            match value.get_ref() {
                DeValue::Array(a) => match a.get(i) {
                    Some(item) => {
                        found = Some(line_at(text, item.span().start));
                        value = item;
                    }
                    None => return found,
                },
                _ => return found,
            }
        }
        match value.get_ref() {
            DeValue::Table(t) => table = t,
            _ => return found,
        }
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
robot = "grub"

[controller]
kind = "mpc"

[reference]
kind = "steps"
goals_deg = [0, 20]
hold_s = 5
"#;

    #[test]
    fn a_minimal_scenario_parses_with_defaults() {
        let f = ScenarioFile::parse(MINIMAL, &[]).unwrap();
        let s = &f.scenario;
        assert_eq!(s.robot, RobotKind::Grub);
        assert_eq!(s.seed, 1);
        assert_eq!(s.controller.kind, ControllerKind::Mpc);
        assert_eq!(
            s.reference.goals_deg,
            Some(vec![GoalRow::One(0.0), GoalRow::One(20.0)])
        );
    }

    #[test]
    fn written_out_and_read_back_is_the_same() {
        let f = ScenarioFile::parse(MINIMAL, &[]).unwrap();
        let back = ScenarioFile::parse(&f.to_toml(), &[]).unwrap();
        assert_eq!(back.scenario, f.scenario);
    }

    #[test]
    fn an_unknown_key_names_its_line_and_path() {
        let text = MINIMAL.replace("hold_s = 5", "hold_s = 5\nholdd = 3");
        let e = ScenarioFile::parse(&text, &[]).unwrap_err().to_string();
        assert!(e.starts_with("<string>:11: reference.holdd:"), "{e}");
        assert!(e.contains("unknown field `holdd`"), "{e}");
    }

    #[test]
    fn a_wrong_type_names_its_line_and_path() {
        let text = MINIMAL.replace("hold_s = 5", "hold_s = \"long\"");
        let e = ScenarioFile::parse(&text, &[]).unwrap_err().to_string();
        assert!(e.starts_with("<string>:10: reference.hold_s:"), "{e}");
    }

    #[test]
    fn a_field_error_is_located_in_the_file() {
        let f = ScenarioFile::parse(MINIMAL, &[]).unwrap();
        let e = f.locate(FieldError::new("reference.hold_s", "must be > 0"));
        assert_eq!(e.to_string(), "<string>:10: reference.hold_s: must be > 0");
        let e = f.locate(FieldError::new("controller.mrac.gamma", "bad"));
        assert_eq!(e.to_string(), "<string>:4: controller.mrac.gamma: bad");
    }

    #[test]
    fn overrides_set_nested_keys_and_are_reported_as_such() {
        let sets: Vec<Override> = [
            "seed=7",
            "controller.mrac.gamma=0.002",
            "plant.payload_lb=1",
        ]
        .iter()
        .map(|s| s.parse().unwrap())
        .collect();
        let f = ScenarioFile::parse(MINIMAL, &sets).unwrap();
        assert_eq!(f.scenario.seed, 7);
        assert_eq!(
            f.scenario.controller.mrac.as_ref().unwrap().gamma,
            Some(Gain::All(0.002))
        );
        assert_eq!(f.scenario.plant.payload_lb, Some(1.0));
        let e = f.locate(FieldError::new("plant.payload_lb", "too heavy"));
        assert!(e.to_string().contains("(set by --set or a sweep)"), "{e}");
        assert!("novalue".parse::<Override>().is_err());
    }
}
