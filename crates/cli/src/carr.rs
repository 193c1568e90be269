//! Paper B's experiments on the simulated compliant ankle rehabilitation robot (CARR):
//! identification of Eq 8 by particle swarm on the truth plant, four SISO controllers
//! (one per muscle) and Table 3's five experiments with Table 4's metrics.
//!
//! # Identification (paper B Eq 8–10)
//! The truth plant ([`softctl_plant::carr::Carr`]) is driven open loop with the paper's
//! signal — a sine of 2 V at 0.05 Hz, twice, into the upper pair and inverted into the
//! lower pair — around [`OPERATING_VOLTAGE`], starting at rest at that operating point's
//! equilibrium. The four muscles' scaled lengths are computed as the hardware computes
//! them: encoder angles (with noise) → inverse kinematics (Eq 1–4) → [`LengthScale`].
//! They are recorded at [`IdentificationSetup::dt`] and Eq 8 is fitted with
//! `identify_single` (one model for four) and `identify_dual` (upper and lower pairs).
//!
//! Eq 8 (`ẍ + P₁x + P₂ẋ = P₃U`) has no offset: its equilibrium for `U = 5 V` is
//! `5 P₃/P₁`, whereas the real muscle's scaled length at 5 V is whatever the mechanism
//! makes it (5.0 here by the scale's construction, but the local gain around it is not
//! 1). A practitioner models the *deviations* around the operating point,
//! `x̃ = x − x_op`, `Ũ = U − U_op`, which is what [`IdentificationSetup::deviations`]
//! does by default; `false` fits the absolute signals as the paper's text reads.
//!
//! # Controllers, one per muscle (paper B Sec. 3)
//! The setpoint of muscle `i` is the scaled length of the inverse kinematics of the
//! desired angles; its measurement is the scaled length of the measured angles.
//!
//! ```text
//! MPC  (Eq 11–12): min Σ_{k=1..T} q (x_k − s_k)² + r Δu_k²,  q = 1, r = 20, T = 10,
//!                  setpoint preview over the horizon, 0 ≤ U ≤ 10 V
//!      model: Eq 8 in deviations (ZOH at dt_control) + a constant input disturbance ŵ,
//!             estimated with [x̃, ẋ̃] by a steady-state Kalman filter (offset-free MPC)
//! PID  (ISA):      U = U_op + K_c (e + 1/T_i ∫e + T_d ė),   e = s − x
//! ILC  (Eq 13):    u_{j+1}(t) = u_j(t) + p e_j(t),  p = 20, u₀ = U_op
//! ```
//!
//! # Sample time
//! Paper B does not give it. [`CarrSetup::dt_control`] defaults to 0.05 s (20 Hz,
//! assumed): the MPC's T = 10 steps then cover 0.5 s, five times the regulators'
//! assumed 0.1 s lag, and a 0.05 Hz wavelength holds 400 ILC samples.
//!
//! # Experiments (Table 3) and metrics (Table 4)
//! See [`Experiment`]. Metrics are taken on the measured angles (encoder noise
//! included), per axis: RMSE, peak error, percentage overshoot (`None` for an axis held
//! at 0); the ILC's first 1 (2 for the rapid experiments) wavelengths are left out.
//!
//! # What the simulated plant shows (honest differences from the hardware)
//! - The simulated muscles are far more sensitive than the hardware's: ±0.35 V moves
//!   the plate ±0.2 rad, so the paper's ±2 V excitation swings the scaled lengths over
//!   2.2–10.5 (signal RMS 3.5), where the plant is strongly nonlinear. Eq 8 fits that
//!   with RMSE ≈ 1.16 (33 % of the signal) and a static gain `P₃/P₁ ≈ 2.35` per V,
//!   with `P₁` on the box's 100 s⁻² bound (the data, at 0.05 Hz, fix only the static
//!   gain and the lag `P₂/P₁` well). A 0.4 V swing inside the experiments' range fits
//!   to 12 % with gain ≈ 4.6 per V. Table 2's hardware values (gain 0.81 per V,
//!   `ω_n` 0.74 rad/s) do not describe this plant; upper and lower fits agree because
//!   the simulated CARR is symmetric, unlike the hardware.
//! - With the identified model and the disturbance estimate both MPCs track to a few
//!   mrad and beat the retuned PID on every moving axis; PID with the paper's gains
//!   read in seconds (T_i = 9 ms < the 50 ms sample) is a saturated limit cycle, and
//!   ILC with `p = 20` diverges to bang-bang (`p·g ≈ 50`); with `p = 0.5 P₁/P₃` it
//!   learns, except on the slow axis of the rapid experiments, whose setpoint flips
//!   sign from one (fast-axis) iteration to the next.

use crate::log::{LogError, McapLog};
use crate::metrics::{overshoot_percent, peak_error, rms_error};
use crate::reference::Sine;
use crate::runner::{run, LoopTiming};
use crate::setup::invalid;
pub use crate::setup::SetupError;
use nalgebra::{Matrix3, SMatrix, Vector1, Vector2, Vector3, Vector4};
use softctl_adapt::identify::{
    identify_dual, identify_single, Excitation, IdentifySettings, MuscleRecord, Recording,
};
use softctl_adapt::ilc::{Ilc, IlcSettings, QFilter};
use softctl_adapt::pid::{AntiWindup, IsaGains, Pid, PidSettings, PAPER_B_TUNING};
use softctl_adapt::pso::{Bounds, PsoSettings};
use softctl_mpc::{AnkleMpc, Limits, LinearModel, MpcSettings, Preview, Scaling, Weights};
use softctl_plant::carr::{Carr, LengthScale, MUSCLES};
use softctl_plant::noise::SensorNoise;
use softctl_plant::pam_linear::PamLinear;
use softctl_plant::Measured;
use std::path::{Path, PathBuf};

/// Operating point of every muscle's regulator, V (assumed: mid-range of the 0–10 V
/// command, so that the paper's ±2 V excitation and the controllers' moves stay inside
/// it; paper B gives no offset).
pub const OPERATING_VOLTAGE: f64 = 5.0;

/// The MPC's horizon T (paper B: 10 steps).
pub const HORIZON: usize = 10;

fn finite_positive(field: &'static str, v: f64) -> Result<(), SetupError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("must be finite and > 0, got {v}")))
    }
}

fn finite_non_negative(field: &'static str, v: f64) -> Result<(), SetupError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("must be finite and ≥ 0, got {v}")))
    }
}

/// The scaled lengths of the four muscles at measured angles `theta` (NaN in, NaN out).
pub fn scaled_lengths(carr: &Carr, scale: &LengthScale, theta: &Vector2<f64>) -> [f64; MUSCLES] {
    let l = carr.params.geometry.lengths(theta);
    l.map(|l| scale.scale(l))
}

// ---------------------------------------------------------------------------------
// Identification
// ---------------------------------------------------------------------------------

/// The swarm's budget.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SwarmBudget {
    /// Paper B: 50 particles × 20 iterations.
    Paper,
    /// 100 particles × 200 iterations (assumed: twenty times the paper's evaluations,
    /// enough for the swarm's best to stop moving on this data).
    Large,
}

impl SwarmBudget {
    /// `(particles, iterations)`.
    pub fn size(self) -> (usize, usize) {
        match self {
            SwarmBudget::Paper => (50, 20),
            SwarmBudget::Large => (100, 200),
        }
    }
}

/// The identification experiment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdentificationSetup {
    /// Excitation (paper B: 2 V, 0.05 Hz, twice, upper pair, inverted lower pair;
    /// offset [`OPERATING_VOLTAGE`]).
    pub excitation: Excitation,
    /// Recording sample time, s (assumed 0.01 s, 100 Hz: fine against the 20 s period
    /// and the 0.1 s regulator lag).
    pub dt: f64,
    /// Plant RK4 steps per recording sample (10: 1 kHz, resolving the footplate's
    /// ≈11 Hz mode).
    pub substeps: usize,
    /// Encoder noise (1σ), rad (assumed 5e-4 rad ≈ 0.03°, a 12-bit encoder's step).
    pub encoder_noise_rad: f64,
    /// Seed of the encoder noise.
    pub noise_seed: u64,
    /// Swarm budget.
    pub budget: SwarmBudget,
    /// Seed of the swarm.
    pub swarm_seed: u64,
    /// Search box of `[P₁, P₂, P₃]`. Default `P₁ ∈ [0, 100]`, `P₂ ∈ [0, 50]`,
    /// `P₃ ∈ [0, 250]` (assumed: the simulated muscles answer within tenths of a second,
    /// so `ω_n = √P₁` up to 10 rad/s, the regulators' pole, must be admitted; static
    /// gains `P₃/P₁` up to 2.5 per V then fit inside the box. softctl-adapt's default
    /// `[0, 2]`, around Table 2's hardware values, pins `P₃` on its bound here).
    pub bounds: Bounds<3>,
    /// Fit deviations from the operating point (default, see the module docs) instead
    /// of the absolute scaled lengths and volts.
    pub deviations: bool,
}

impl Default for IdentificationSetup {
    fn default() -> Self {
        IdentificationSetup {
            excitation: Excitation {
                offset: OPERATING_VOLTAGE,
                ..Excitation::default()
            },
            dt: 0.01,
            substeps: 10,
            encoder_noise_rad: 5e-4,
            noise_seed: 7,
            budget: SwarmBudget::Paper,
            swarm_seed: 1,
            bounds: Bounds {
                lo: [0.0; 3],
                hi: [100.0, 50.0, 250.0],
            },
            deviations: true,
        }
    }
}

impl IdentificationSetup {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SetupError> {
        self.excitation
            .validate()
            .map_err(|e| invalid("excitation", e.to_string()))?;
        let e = &self.excitation;
        if e.offset - e.amplitude.abs() < 0.0 || e.offset + e.amplitude.abs() > 10.0 {
            return Err(invalid(
                "excitation",
                "offset ± amplitude must stay inside 0–10 V",
            ));
        }
        finite_positive("dt", self.dt)?;
        if self.dt > e.duration() / 10.0 {
            return Err(invalid("dt", "must give at least 10 samples"));
        }
        if self.substeps == 0 {
            return Err(invalid("substeps", "must be ≥ 1"));
        }
        finite_non_negative("encoder_noise_rad", self.encoder_noise_rad)?;
        self.bounds
            .validate()
            .map_err(|e| invalid("bounds", e.to_string()))
    }
}

/// One fitted Eq 8 model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FittedModel {
    /// The parameters.
    pub model: PamLinear,
    /// RMSE of the model's simulated length against each muscle's recording it was
    /// fitted to (scaled units; the dual fits fill two entries, the rest are NaN).
    pub rmse: [f64; MUSCLES],
    /// The swarm's best fitness (sum of the RMSEs, paper B's fitness).
    pub fitness: f64,
}

/// The recording of the identification experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct ExcitationData {
    /// Sample time, s.
    pub dt: f64,
    /// Scaled length of each muscle at each sample (absolute, from the measured angles).
    pub length: [Vec<f64>; MUSCLES],
    /// Commanded voltage of each muscle at each sample, V.
    pub voltage: [Vec<f64>; MUSCLES],
    /// Scaled length of every muscle at the operating point's equilibrium.
    pub length_op: [f64; MUSCLES],
    /// The operating voltage, V.
    pub voltage_op: f64,
}

impl ExcitationData {
    /// RMS of each muscle's length deviation from the operating point (the size of the
    /// signal a fit's RMSE is judged against).
    pub fn signal_rms(&self) -> [f64; MUSCLES] {
        core::array::from_fn(|i| {
            let op = vec![self.length_op[i]; self.length[i].len()];
            rms_error(&op, &self.length[i])
        })
    }
}

/// The identification's results.
#[derive(Clone, Debug, PartialEq)]
pub struct Identification {
    /// The setup it ran.
    pub setup: IdentificationSetup,
    /// The recording.
    pub data: ExcitationData,
    /// Single-model setup (one model for all four).
    pub single: FittedModel,
    /// Dual-model setup: PAMs 1–2.
    pub upper: FittedModel,
    /// Dual-model setup: PAMs 3–4.
    pub lower: FittedModel,
}

impl Identification {
    /// The fitted models for the controllers.
    pub fn models(&self) -> CarrModels {
        CarrModels {
            single: self.single.model,
            upper: self.upper.model,
            lower: self.lower.model,
        }
    }
}

/// Drives the truth plant with the paper's excitation and records the four scaled
/// lengths from the encoder angles.
pub fn record_excitation(setup: &IdentificationSetup) -> Result<ExcitationData, SetupError> {
    setup.validate()?;
    let carr = Carr::default();
    let scale = LengthScale::default();
    let e = setup.excitation;
    let x0 = carr
        .equilibrium(&[e.offset; MUSCLES])
        .ok_or(SetupError::Equilibrium(e.offset))?;
    let length_op = scaled_lengths(&carr, &scale, &carr.measure(&x0));
    let timing = LoopTiming {
        dt_control: setup.dt,
        substeps: setup.substeps,
        duration: e.duration(),
    };
    let mut noise = SensorNoise::new(Vector2::repeat(setup.encoder_noise_rad), setup.noise_seed);
    let mut length: [Vec<f64>; MUSCLES] = Default::default();
    let mut voltage: [Vec<f64>; MUSCLES] = Default::default();
    run(
        &carr,
        x0,
        timing,
        &mut noise,
        |t, _y| Vector4::from(e.voltages(t)),
        |tick| {
            let l = scaled_lengths(&carr, &scale, &tick.y);
            for i in 0..MUSCLES {
                length[i].push(l[i]);
                voltage[i].push(tick.u[i]);
            }
        },
    );
    Ok(ExcitationData {
        dt: setup.dt,
        length,
        voltage,
        length_op,
        voltage_op: e.offset,
    })
}

/// Runs paper B's identification on the simulated plant: records the excitation and
/// fits the single and the dual setups.
pub fn identify(setup: &IdentificationSetup) -> Result<Identification, SetupError> {
    let data = record_excitation(setup)?;
    // The signals the fit sees: deviations from the operating point, or absolute.
    let (lo, vo) = if setup.deviations {
        (data.length_op, data.voltage_op)
    } else {
        ([0.0; MUSCLES], 0.0)
    };
    let length: [Vec<f64>; MUSCLES] =
        core::array::from_fn(|i| data.length[i].iter().map(|l| l - lo[i]).collect());
    let voltage: [Vec<f64>; MUSCLES] =
        core::array::from_fn(|i| data.voltage[i].iter().map(|v| v - vo).collect());
    let rec = |i: usize| MuscleRecord::new(&length[i], &voltage[i]);
    let all = Recording {
        dt: data.dt,
        muscles: [rec(0), rec(1), rec(2), rec(3)],
    };
    let upper = Recording {
        dt: data.dt,
        muscles: [rec(0), rec(1)],
    };
    let lower = Recording {
        dt: data.dt,
        muscles: [rec(2), rec(3)],
    };
    let (_, iterations) = setup.budget.size();
    let settings = IdentifySettings {
        pso: PsoSettings {
            iterations,
            seed: setup.swarm_seed,
            ..PsoSettings::default()
        },
        bounds: setup.bounds,
    };
    let (single, dual) = match setup.budget {
        SwarmBudget::Paper => (
            identify_single::<50, 4>(&all, &settings),
            identify_dual::<50>(&upper, &lower, &settings),
        ),
        SwarmBudget::Large => (
            identify_single::<100, 4>(&all, &settings),
            identify_dual::<100>(&upper, &lower, &settings),
        ),
    };
    let (single, dual) = (
        single.map_err(SetupError::Identify)?,
        dual.map_err(SetupError::Identify)?,
    );
    let rmse = |m: &PamLinear, i: usize| softctl_adapt::identify::rmse(m, data.dt, &rec(i));
    let fitted = |m: PamLinear, fitness: f64, muscles: &[usize]| {
        let mut r = [f64::NAN; MUSCLES];
        for &i in muscles {
            r[i] = rmse(&m, i);
        }
        FittedModel {
            model: m,
            rmse: r,
            fitness,
        }
    };
    Ok(Identification {
        setup: *setup,
        single: fitted(single.model, single.result.fitness, &[0, 1, 2, 3]),
        upper: fitted(dual.upper.model, dual.upper.result.fitness, &[0, 1]),
        lower: fitted(dual.lower.model, dual.lower.result.fitness, &[2, 3]),
        data,
    })
}

// ---------------------------------------------------------------------------------
// Experiments
// ---------------------------------------------------------------------------------

/// Table 3's experiments.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Experiment {
    /// θ_x: 0.05 Hz, 0.2 rad; θ_y held at 0.
    XAxis,
    /// θ_y: 0.05 Hz, 0.2 rad; θ_x held at 0.
    YAxis,
    /// Both at 0.05 Hz, 0.1 rad.
    XAndY,
    /// θ_x: 0.1 Hz, 0.1 rad; θ_y: 0.05 Hz, 0.1 rad.
    RapidX,
    /// θ_x: 0.05 Hz, 0.1 rad; θ_y: 0.1 Hz, 0.1 rad. Table 3 prints 1 Hz; 0.1 Hz is
    /// taken (assumed): it mirrors Rapid X, and with 1 Hz the paper's 10 wavelengths
    /// would last 10 s, half a period of the 0.05 Hz X axis.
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
    /// single wavelength of the input"; for the rapid experiments the two-axis setpoint
    /// itself only repeats every two of them).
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

    /// The desired angles `(θ_x, θ_y)` at `t`, rad.
    pub fn angles(self, t: f64) -> Vector2<f64> {
        let (fx, ax, fy, ay) = self.waves();
        let s = |f: f64, a: f64| Sine {
            amplitude: a,
            frequency: f,
            phase: 0.0,
            offset: 0.0,
        };
        Vector2::new(s(fx, ax).at(t), s(fy, ay).at(t))
    }
}

/// The controllers compared.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CarrControl {
    /// ISA PID per muscle, retuned for the simulated plant ([`CarrSetup::pid_gains`]).
    Pid,
    /// ISA PID per muscle with paper B's printed gains read in seconds.
    PidPaperGains,
    /// P-type ILC per muscle (paper B Eq 13) with paper B's `p = 20`.
    Ilc,
    /// P-type ILC per muscle with `p` retuned for the simulated plant
    /// ([`CarrSetup::ilc_gain_retuned`]).
    IlcRetuned,
    /// MPC per muscle with one Eq 8 model for all four.
    MpcSingle,
    /// MPC per muscle with the upper model for PAMs 1–2 and the lower for 3–4.
    MpcDual,
}

impl CarrControl {
    /// Table 4's controllers in its order.
    pub const TABLE4: [CarrControl; 4] = [
        CarrControl::Pid,
        CarrControl::Ilc,
        CarrControl::MpcSingle,
        CarrControl::MpcDual,
    ];

    /// Table 4's name.
    pub fn name(self) -> &'static str {
        match self {
            CarrControl::Pid => "PID",
            CarrControl::PidPaperGains => "PID (paper gains)",
            CarrControl::Ilc => "ILC",
            CarrControl::IlcRetuned => "ILC (retuned p)",
            CarrControl::MpcSingle => "MPC single",
            CarrControl::MpcDual => "MPC dual",
        }
    }
}

/// The controllers' Eq 8 models.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CarrModels {
    /// Single-model setup.
    pub single: PamLinear,
    /// Dual setup, PAMs 1–2.
    pub upper: PamLinear,
    /// Dual setup, PAMs 3–4.
    pub lower: PamLinear,
}

impl CarrModels {
    /// Table 2's values (identified on the hardware).
    pub const TABLE2: CarrModels = CarrModels {
        single: PamLinear::SINGLE,
        upper: PamLinear::UPPER,
        lower: PamLinear::LOWER,
    };

    /// The model of muscle `i` under `control` (dual: upper for 0–1, lower for 2–3).
    pub fn for_muscle(&self, control: CarrControl, i: usize) -> PamLinear {
        match control {
            CarrControl::MpcDual if i < 2 => self.upper,
            CarrControl::MpcDual => self.lower,
            _ => self.single,
        }
    }

    fn validate(&self) -> Result<(), SetupError> {
        for m in [self.single, self.upper, self.lower] {
            let ok = m.to_array().iter().all(|p| p.is_finite() && *p >= 0.0) && m.p3 > 0.0;
            if !ok {
                return Err(invalid(
                    "models",
                    format!("P₁, P₂ ≥ 0 and P₃ > 0, all finite; got {m:?}"),
                ));
            }
        }
        Ok(())
    }
}

/// Where the controllers' models come from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ModelSource {
    /// Identified on the simulated plant with [`IdentificationSetup::default`] (paper
    /// B's method; the default).
    Identified,
    /// Table 2 (the hardware's models).
    Table2,
    /// Given models (e.g. from an [`Identification`] already run).
    Given(CarrModels),
}

impl ModelSource {
    /// The models (runs the identification for [`ModelSource::Identified`]).
    pub fn resolve(&self) -> Result<CarrModels, SetupError> {
        match self {
            ModelSource::Identified => Ok(identify(&IdentificationSetup::default())?.models()),
            ModelSource::Table2 => Ok(CarrModels::TABLE2),
            ModelSource::Given(m) => Ok(*m),
        }
    }
}

/// One CARR run's setup.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CarrSetup {
    /// The experiment (Table 3).
    pub experiment: Experiment,
    /// The controller.
    pub control: CarrControl,
    /// The Eq 8 models of the MPCs (and of the PID's retuning).
    pub models: ModelSource,
    /// Controller sample time, s (assumed 0.05 s, see the module docs).
    pub dt_control: f64,
    /// Plant RK4 steps per control sample (1 kHz by default).
    pub substeps: usize,
    /// Encoder noise (1σ), rad (assumed 5e-4 rad).
    pub encoder_noise_rad: f64,
    /// Seed of the encoder noise.
    pub seed: u64,
    /// MPC output weight q (paper B: 1).
    pub mpc_q: f64,
    /// MPC input-rate weight r (paper B: 20).
    pub mpc_r: f64,
    /// PID gains of [`CarrControl::Pid`]; `None` retunes by the IMC rule on the single
    /// Eq 8 model ([`imc_pid`], with [`CarrSetup::pid_lambda`]).
    pub pid_gains: Option<IsaGains>,
    /// IMC closed-loop time constant λ of the retuned PID, s (assumed 0.3 s: three
    /// regulator lags, slow enough that the unmodelled lag and the footplate's mode do
    /// not destabilise the loop at 20 Hz).
    pub pid_lambda: f64,
    /// ILC learning gain p of [`CarrControl::Ilc`], V per scaled length unit (paper B:
    /// 20).
    pub ilc_gain: f64,
    /// ILC learning gain of [`CarrControl::IlcRetuned`]; `None`: half the inverse static
    /// gain of the single Eq 8 model, `p = 0.5 P₁/P₃` (assumed: the classical
    /// convergence condition `|1 − p g| < 1` at low frequency, with margin for the
    /// unmodelled lag).
    pub ilc_gain_retuned: Option<f64>,
}

impl Default for CarrSetup {
    fn default() -> Self {
        CarrSetup {
            experiment: Experiment::XAxis,
            control: CarrControl::MpcSingle,
            models: ModelSource::Identified,
            dt_control: 0.05,
            substeps: 50,
            encoder_noise_rad: 5e-4,
            seed: 1,
            mpc_q: 1.0,
            mpc_r: 20.0,
            pid_gains: None,
            pid_lambda: 0.3,
            ilc_gain: 20.0,
            ilc_gain_retuned: None,
        }
    }
}

impl CarrSetup {
    /// Checks every field (the models are checked when resolved).
    pub fn validate(&self) -> Result<(), SetupError> {
        finite_positive("dt_control", self.dt_control)?;
        if self.dt_control > self.experiment.wavelength() / 20.0 {
            return Err(invalid(
                "dt_control",
                "must give at least 20 samples per wavelength",
            ));
        }
        if self.substeps == 0 {
            return Err(invalid("substeps", "must be ≥ 1"));
        }
        finite_non_negative("encoder_noise_rad", self.encoder_noise_rad)?;
        finite_non_negative("mpc_q", self.mpc_q)?;
        finite_positive("mpc_r", self.mpc_r)?;
        if let Some(g) = self.pid_gains {
            if !(g.kc.is_finite()
                && g.ti > 0.0
                && !g.ti.is_nan()
                && g.td.is_finite()
                && g.td >= 0.0)
            {
                return Err(invalid("pid_gains", format!("invalid ISA gains {g:?}")));
            }
        }
        finite_positive("pid_lambda", self.pid_lambda)?;
        if !self.ilc_gain.is_finite() {
            return Err(invalid("ilc_gain", "must be finite"));
        }
        if self.ilc_gain_retuned.is_some_and(|p| !p.is_finite()) {
            return Err(invalid("ilc_gain_retuned", "must be finite"));
        }
        if let ModelSource::Given(m) = &self.models {
            m.validate()?;
        }
        Ok(())
    }

    /// Wavelengths this setup runs (the ILC's extra learning ones included).
    pub fn wavelengths(&self) -> usize {
        let e = self.experiment;
        match self.control {
            CarrControl::Ilc | CarrControl::IlcRetuned => {
                e.wavelengths() + e.ilc_learning_wavelengths()
            }
            _ => e.wavelengths(),
        }
    }

    /// Time the metrics start from, s (after the ILC's learning wavelengths).
    pub fn metrics_start(&self) -> f64 {
        match self.control {
            CarrControl::Ilc | CarrControl::IlcRetuned => {
                self.experiment.ilc_learning_wavelengths() as f64 * self.experiment.wavelength()
            }
            _ => 0.0,
        }
    }
}

/// IMC-PID for Eq 8 (Rivera, Morari & Skogestad 1986): for `G = P₃/(s² + P₂s + P₁)`
/// and the closed loop `1/(λs + 1)`, the ISA gains cancel the model's poles:
/// `K_c = P₂/(P₃ λ)`, `T_i = P₂/P₁`, `T_d = 1/P₂`.
pub fn imc_pid(model: &PamLinear, lambda: f64) -> IsaGains {
    IsaGains {
        kc: model.p2 / (model.p3 * lambda),
        ti: if model.p1 > 0.0 {
            model.p2 / model.p1
        } else {
            f64::INFINITY
        },
        td: if model.p2 > 0.0 { 1.0 / model.p2 } else { 0.0 },
    }
}

/// The ILC's buffers for `setup`: input (u₀ = [`OPERATING_VOLTAGE`]) and error of each
/// muscle, one wavelength of samples each; empty for the other controllers.
fn ilc_buffers(setup: &CarrSetup) -> Vec<Vec<f64>> {
    if !matches!(setup.control, CarrControl::Ilc | CarrControl::IlcRetuned) {
        return Vec::new();
    }
    let n = (setup.experiment.wavelength() / setup.dt_control).round() as usize;
    (0..2 * MUSCLES)
        .map(|k| vec![if k % 2 == 0 { OPERATING_VOLTAGE } else { 0.0 }; n])
        .collect()
}

// ---------------------------------------------------------------------------------
// The controller stacks
// ---------------------------------------------------------------------------------

/// Offset-free state estimate of one muscle: Eq 8 in deviations plus a constant input
/// disturbance `w` (V), `[x̃, ẋ̃, w]`, by a steady-state Kalman filter on the measured
/// length.
#[derive(Clone, Debug)]
struct DisturbanceObserver {
    a: Matrix3<f64>,
    b: Vector3<f64>,
    gain: Vector3<f64>,
    x: Vector3<f64>,
}

impl DisturbanceObserver {
    /// Process noise per step on `[x̃, ẋ̃, w]` and measurement noise (assumed: the
    /// disturbance may move 0.3 V per √s, so a wrong model's mismatch is absorbed
    /// within a few tenths of a second; the length's noise is the encoder's, ≈0.005
    /// scaled units).
    fn new(a_d: &SMatrix<f64, 2, 2>, b_d: &Vector2<f64>, dt: f64) -> Self {
        let mut a = Matrix3::zeros();
        a.fixed_view_mut::<2, 2>(0, 0).copy_from(a_d);
        a[(0, 2)] = b_d[0];
        a[(1, 2)] = b_d[1];
        a[(2, 2)] = 1.0;
        let b = Vector3::new(b_d[0], b_d[1], 0.0);
        let q = Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-4 * dt, 0.09 * dt));
        let r = 0.005f64 * 0.005;
        let c = Vector3::new(1.0, 0.0, 0.0);
        // Riccati iteration of the filter's predicted covariance to its steady state.
        let mut p = Matrix3::identity();
        for _ in 0..2000 {
            let pc = p * c;
            let s = c.dot(&pc) + r;
            let p_post = p - pc * pc.transpose() / s;
            p = a * p_post * a.transpose() + q;
        }
        let pc = p * c;
        let gain = pc / (c.dot(&pc) + r);
        DisturbanceObserver {
            a,
            b,
            gain,
            x: Vector3::zeros(),
        }
    }

    /// Prediction with the deviation input applied since the last sample, then the
    /// correction by measurement `y` (skipped when `y` is not finite).
    fn update(&mut self, u_prev: f64, y: f64) -> Vector3<f64> {
        let pred = self.a * self.x + self.b * u_prev;
        if y.is_finite() && pred.iter().all(|v| v.is_finite()) {
            self.x = pred + self.gain * (y - pred[0]);
        } else if pred.iter().all(|v| v.is_finite()) {
            self.x = pred;
        }
        self.x
    }
}

/// One muscle's MPC.
struct MuscleMpc {
    mpc: Box<AnkleMpc>,
    b: Vector2<f64>,
    observer: DisturbanceObserver,
}

/// A controller stack for the four muscles.
enum Stack<'a> {
    Pid(Vec<Pid>),
    Ilc(Vec<Ilc<&'a mut [f64]>>),
    Mpc(Vec<MuscleMpc>),
}

/// What one tick of the stack decided.
#[derive(Clone, Copy, Debug, Default)]
struct Decision {
    u: [f64; MUSCLES],
    iterations: u32,
    optimal: bool,
}

/// The controllers of one run, with the kinematics that turn angles into setpoint and
/// measured lengths.
struct CarrController<'a> {
    carr: Carr,
    scale: LengthScale,
    experiment: Experiment,
    dt: f64,
    /// Scaled lengths at the operating point's equilibrium.
    length_op: [f64; MUSCLES],
    stack: Stack<'a>,
    /// The last applied voltages.
    u_last: [f64; MUSCLES],
}

impl<'a> CarrController<'a> {
    /// The stack for `setup`; the ILC plays and learns in `ilc_buffers` (input and error
    /// of each muscle, one wavelength each: see [`ilc_buffers`]).
    fn new(
        setup: &CarrSetup,
        models: &CarrModels,
        length_op: [f64; MUSCLES],
        ilc_buffers: &'a mut [Vec<f64>],
    ) -> Result<Self, SetupError> {
        let dt = setup.dt_control;
        let stack = match setup.control {
            CarrControl::Pid | CarrControl::PidPaperGains => {
                let gains = match setup.control {
                    CarrControl::PidPaperGains => PAPER_B_TUNING,
                    _ => setup
                        .pid_gains
                        .unwrap_or_else(|| imc_pid(&models.single, setup.pid_lambda)),
                };
                let mut pids = Vec::with_capacity(MUSCLES);
                for _ in 0..MUSCLES {
                    let mut pid = Pid::new(PidSettings {
                        gains,
                        dt,
                        output_min: 0.0,
                        output_max: 10.0,
                        derivative_on_measurement: true,
                        anti_windup: AntiWindup::BackCalculation {
                            tracking_time: None,
                        },
                        ..PidSettings::default()
                    })
                    .map_err(SetupError::Baseline)?;
                    // Bumpless start at the operating point.
                    pid.set_integral(OPERATING_VOLTAGE);
                    pids.push(pid);
                }
                Stack::Pid(pids)
            }
            CarrControl::Ilc | CarrControl::IlcRetuned => {
                let gain = match setup.control {
                    CarrControl::Ilc => setup.ilc_gain,
                    _ => setup
                        .ilc_gain_retuned
                        .unwrap_or(0.5 * models.single.p1 / models.single.p3),
                };
                let mut ilcs = Vec::with_capacity(MUSCLES);
                let mut buffers = ilc_buffers.iter_mut();
                while let (Some(input), Some(error)) = (buffers.next(), buffers.next()) {
                    ilcs.push(
                        Ilc::from_slices(
                            input,
                            error,
                            IlcSettings {
                                gain,
                                lead: false,
                                q_filter: QFilter::None,
                                output_min: 0.0,
                                output_max: 10.0,
                            },
                        )
                        .map_err(SetupError::Baseline)?,
                    );
                }
                Stack::Ilc(ilcs)
            }
            CarrControl::MpcSingle | CarrControl::MpcDual => {
                let mut mpcs = Vec::with_capacity(MUSCLES);
                for i in 0..MUSCLES {
                    let model = models.for_muscle(setup.control, i);
                    let d = softctl_plant::zoh(&model.state_space(), dt);
                    let linear = LinearModel {
                        a: d.a,
                        b: d.b,
                        c: SMatrix::<f64, 1, 2>::new(1.0, 0.0),
                    };
                    // Eq 11: q (y − s)² + r Δu², no weight on u itself.
                    let weights = Weights::diagonal(
                        Vector1::new(setup.mpc_q),
                        Vector1::new(0.0),
                        Vector1::new(setup.mpc_r),
                    );
                    // The 0–10 V box, in deviations from the operating point.
                    let limits = Limits::input_box(
                        Vector1::new(-OPERATING_VOLTAGE),
                        Vector1::new(10.0 - OPERATING_VOLTAGE),
                    );
                    let mpc = AnkleMpc::new(
                        &linear,
                        &weights,
                        &limits,
                        &Scaling::default(),
                        &MpcSettings::default(),
                    )
                    .map_err(SetupError::Mpc)?;
                    let b = Vector2::new(d.b[(0, 0)], d.b[(1, 0)]);
                    mpcs.push(MuscleMpc {
                        mpc: Box::new(mpc),
                        b,
                        observer: DisturbanceObserver::new(&d.a, &b, dt),
                    });
                }
                Stack::Mpc(mpcs)
            }
        };
        Ok(CarrController {
            carr: Carr::default(),
            scale: LengthScale::default(),
            experiment: setup.experiment,
            dt,
            length_op,
            stack,
            u_last: [OPERATING_VOLTAGE; MUSCLES],
        })
    }

    /// The four muscles' setpoints (scaled lengths) at `t`.
    fn setpoints(&self, t: f64) -> [f64; MUSCLES] {
        scaled_lengths(&self.carr, &self.scale, &self.experiment.angles(t))
    }

    /// One tick: measured angles `y` at time `t` → four voltages, always finite and in
    /// 0–10 V.
    fn step(&mut self, t: f64, y: &Vector2<f64>) -> Decision {
        let s = self.setpoints(t);
        let m = scaled_lengths(&self.carr, &self.scale, y);
        let mut d = Decision {
            optimal: true,
            ..Decision::default()
        };
        let preview: [[f64; MUSCLES]; HORIZON] = match self.stack {
            Stack::Mpc(_) => core::array::from_fn(|k| self.setpoints(t + (k + 1) as f64 * self.dt)),
            _ => [[0.0; MUSCLES]; HORIZON],
        };
        match &mut self.stack {
            Stack::Pid(pids) => {
                for i in 0..MUSCLES {
                    d.u[i] = pids[i].step(s[i], m[i]).u;
                }
            }
            Stack::Ilc(ilcs) => {
                for i in 0..MUSCLES {
                    d.u[i] = ilcs[i].step(s[i], m[i]).u;
                }
            }
            Stack::Mpc(mpcs) => {
                for (i, c) in mpcs.iter_mut().enumerate() {
                    let u_prev = self.u_last[i] - OPERATING_VOLTAGE;
                    let est = c.observer.update(u_prev, m[i] - self.length_op[i]);
                    let sp: [Vector1<f64>; HORIZON] =
                        core::array::from_fn(|k| Vector1::new(preview[k][i] - self.length_op[i]));
                    let step = c.mpc.step(
                        &Vector2::new(est[0], est[1]),
                        &Vector1::new(u_prev),
                        Preview::Sequence(&sp),
                        Preview::Held(c.b * est[2]),
                    );
                    d.u[i] = step.u[0] + OPERATING_VOLTAGE;
                    d.iterations += step.info.iterations;
                    d.optimal &= step.info.status.is_optimal();
                }
            }
        }
        // Last line of defence: whatever a controller returned, a valve sees a finite
        // voltage inside its range (the last good one otherwise).
        for i in 0..MUSCLES {
            let v = d.u[i];
            d.u[i] = if v.is_finite() {
                v.clamp(0.0, 10.0)
            } else {
                self.u_last[i]
            };
        }
        self.u_last = d.u;
        d
    }
}

// ---------------------------------------------------------------------------------
// Runs and metrics
// ---------------------------------------------------------------------------------

/// Table 4's metrics of one axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisMetrics {
    /// RMSE of the measured angle, rad.
    pub rmse: f64,
    /// Peak error `max |s − y|`, rad.
    pub peak: f64,
    /// Percentage overshoot; `None` for an axis held at 0 (the paper's N/A).
    pub overshoot: Option<f64>,
}

/// The result of a CARR run.
#[derive(Clone, Debug)]
pub struct CarrRun {
    /// The setup it ran.
    pub setup: CarrSetup,
    /// The controllers' models.
    pub models: CarrModels,
    /// Tick times, s.
    pub t: Vec<f64>,
    /// True state `[θx, θy, ωx, ωy, p1..p4]` at each tick.
    pub x: Vec<[f64; 8]>,
    /// Measured angles `[θx, θy]` (with noise) at each tick, rad.
    pub y: Vec<[f64; 2]>,
    /// Desired angles at each tick, rad.
    pub reference: Vec<[f64; 2]>,
    /// Setpoint scaled lengths of the four muscles at each tick.
    pub setpoint_length: Vec<[f64; MUSCLES]>,
    /// Measured scaled lengths of the four muscles at each tick.
    pub measured_length: Vec<[f64; MUSCLES]>,
    /// Applied voltages at each tick, V.
    pub u: Vec<[f64; MUSCLES]>,
    /// QP iterations of the four MPCs at each tick (0 for PID and ILC).
    pub iterations: Vec<u32>,
    /// Ticks where some MPC's solve did not end optimal.
    pub solver_failures: usize,
    /// Metrics per axis `[θx, θy]` over the scored part of the run.
    pub metrics: [AxisMetrics; 2],
}

/// Runs one CARR setup in closed loop.
pub fn run_carr(setup: &CarrSetup) -> Result<CarrRun, SetupError> {
    setup.validate()?;
    let models = setup.models.resolve()?;
    models.validate()?;
    let carr = Carr::default();
    let scale = LengthScale::default();
    let x0 = carr
        .equilibrium(&[OPERATING_VOLTAGE; MUSCLES])
        .ok_or(SetupError::Equilibrium(OPERATING_VOLTAGE))?;
    let length_op = scaled_lengths(&carr, &scale, &carr.measure(&x0));
    let mut buffers = ilc_buffers(setup);
    let mut controller = CarrController::new(setup, &models, length_op, &mut buffers)?;
    let e = setup.experiment;
    let timing = LoopTiming {
        dt_control: setup.dt_control,
        substeps: setup.substeps,
        duration: setup.wavelengths() as f64 * e.wavelength(),
    };
    let mut noise = SensorNoise::new(Vector2::repeat(setup.encoder_noise_rad), setup.seed);
    let mut out = CarrRun {
        setup: *setup,
        models,
        t: Vec::new(),
        x: Vec::new(),
        y: Vec::new(),
        reference: Vec::new(),
        setpoint_length: Vec::new(),
        measured_length: Vec::new(),
        u: Vec::new(),
        iterations: Vec::new(),
        solver_failures: 0,
        metrics: [AxisMetrics {
            rmse: f64::NAN,
            peak: f64::NAN,
            overshoot: None,
        }; 2],
    };
    let mut decisions = Vec::new();
    run(
        &carr,
        x0,
        timing,
        &mut noise,
        |t, y| {
            let d = controller.step(t, y);
            decisions.push(d);
            Vector4::from(d.u)
        },
        |tick| {
            let r = e.angles(tick.t);
            out.t.push(tick.t);
            out.x.push(tick.x.into());
            out.y.push([tick.y[0], tick.y[1]]);
            out.reference.push([r[0], r[1]]);
            out.setpoint_length.push(scaled_lengths(&carr, &scale, &r));
            out.measured_length
                .push(scaled_lengths(&carr, &scale, &tick.y));
            out.u.push([tick.u[0], tick.u[1], tick.u[2], tick.u[3]]);
        },
    );
    for d in &decisions {
        out.iterations.push(d.iterations);
        out.solver_failures += usize::from(!d.optimal);
    }
    out.metrics = out.axis_metrics(setup.metrics_start());
    Ok(out)
}

impl CarrRun {
    /// Table 4's metrics per axis over the ticks from `start` s on.
    pub fn axis_metrics(&self, start: f64) -> [AxisMetrics; 2] {
        let k0 = self
            .t
            .iter()
            .position(|t| *t >= start - 1e-9)
            .unwrap_or(self.t.len());
        core::array::from_fn(|a| {
            let s: Vec<f64> = self.reference[k0..].iter().map(|r| r[a]).collect();
            let y: Vec<f64> = self.y[k0..].iter().map(|y| y[a]).collect();
            AxisMetrics {
                rmse: rms_error(&s, &y),
                peak: peak_error(&s, &y),
                overshoot: overshoot_percent(&s, &y),
            }
        })
    }

    /// Writes the run as an MCAP log: `/carr/state`, `/carr/measurement`,
    /// `/carr/reference`, `/carr/input` and `/carr/controller`, one message per control
    /// tick.
    pub fn write_mcap(&self, path: impl AsRef<Path>) -> Result<PathBuf, LogError> {
        let mut log = McapLog::create(path)?;
        let state = log.channel(
            "/carr/state",
            "softctl.CarrState",
            &[
                ("theta_x_rad", "footplate angle about x, rad"),
                ("theta_y_rad", "footplate angle about y, rad"),
                ("omega_x_rad_s", "angular rate about x, rad/s"),
                ("omega_y_rad_s", "angular rate about y, rad/s"),
                ("p1_pa", "muscle 1 pressure, Pa gauge"),
                ("p2_pa", "muscle 2 pressure, Pa gauge"),
                ("p3_pa", "muscle 3 pressure, Pa gauge"),
                ("p4_pa", "muscle 4 pressure, Pa gauge"),
            ],
        )?;
        let meas = log.channel(
            "/carr/measurement",
            "softctl.CarrMeasurement",
            &[
                ("theta_x_rad", "encoder angle about x, rad"),
                ("theta_y_rad", "encoder angle about y, rad"),
                (
                    "length1_scaled",
                    "muscle 1 scaled length from the encoders, 0–10",
                ),
                (
                    "length2_scaled",
                    "muscle 2 scaled length from the encoders, 0–10",
                ),
                (
                    "length3_scaled",
                    "muscle 3 scaled length from the encoders, 0–10",
                ),
                (
                    "length4_scaled",
                    "muscle 4 scaled length from the encoders, 0–10",
                ),
            ],
        )?;
        let reference = log.channel(
            "/carr/reference",
            "softctl.CarrReference",
            &[
                ("theta_x_rad", "desired angle about x, rad"),
                ("theta_y_rad", "desired angle about y, rad"),
                ("length1_scaled", "muscle 1 setpoint, scaled length 0–10"),
                ("length2_scaled", "muscle 2 setpoint, scaled length 0–10"),
                ("length3_scaled", "muscle 3 setpoint, scaled length 0–10"),
                ("length4_scaled", "muscle 4 setpoint, scaled length 0–10"),
            ],
        )?;
        let input = log.channel(
            "/carr/input",
            "softctl.RegulatorCommand",
            &[
                ("v1_v", "muscle 1 regulator command, V"),
                ("v2_v", "muscle 2 regulator command, V"),
                ("v3_v", "muscle 3 regulator command, V"),
                ("v4_v", "muscle 4 regulator command, V"),
            ],
        )?;
        let controller = log.channel(
            "/carr/controller",
            "softctl.ControllerStatus",
            &[(
                "solver_iterations",
                "QP iterations of the four MPCs this tick",
            )],
        )?;
        for k in 0..self.t.len() {
            let t = self.t[k];
            log.write(state, t, &self.x[k])?;
            let (y, m) = (self.y[k], self.measured_length[k]);
            log.write(meas, t, &[y[0], y[1], m[0], m[1], m[2], m[3]])?;
            let (r, s) = (self.reference[k], self.setpoint_length[k]);
            log.write(reference, t, &[r[0], r[1], s[0], s[1], s[2], s[3]])?;
            log.write(input, t, &self.u[k])?;
            log.write(controller, t, &[f64::from(self.iterations[k])])?;
        }
        log.finish()
    }
}

// ---------------------------------------------------------------------------------
// Table 4
// ---------------------------------------------------------------------------------

/// One row of Table 4: an experiment under a controller, metrics per axis (rad).
#[derive(Clone, Debug, PartialEq)]
pub struct Table4Row {
    /// The experiment.
    pub experiment: Experiment,
    /// The controller's name ([`CarrControl::name`]).
    pub controller: &'static str,
    /// RMSE `[x, y]`.
    pub rmse: [f64; 2],
    /// Peak error `[x, y]`.
    pub peak: [f64; 2],
    /// Percentage overshoot `[x, y]` (`None`: N/A).
    pub overshoot: [Option<f64>; 2],
}

impl Table4Row {
    fn from_metrics(
        experiment: Experiment,
        controller: &'static str,
        m: &[AxisMetrics; 2],
    ) -> Self {
        Table4Row {
            experiment,
            controller,
            rmse: [m[0].rmse, m[1].rmse],
            peak: [m[0].peak, m[1].peak],
            overshoot: [m[0].overshoot, m[1].overshoot],
        }
    }

    /// Paper B's row for the same experiment and controller, if it has one.
    pub fn paper(&self) -> Option<Table4Row> {
        paper_table4()
            .into_iter()
            .find(|r| r.experiment == self.experiment && r.controller == self.controller)
    }
}

/// Paper B's Table 4 (hardware), in its order.
pub fn paper_table4() -> Vec<Table4Row> {
    type PaperRow = (f64, f64, f64, f64, Option<f64>, Option<f64>);
    const ROWS: [[PaperRow; 4]; 5] = [
        [
            (0.0485, 0.0088, 0.1081, 0.0356, Some(10.4), None),
            (0.0598, 0.0109, 0.1309, 0.0261, Some(8.2), None),
            (0.0294, 0.0112, 0.0654, 0.0151, Some(8.6), None),
            (0.0366, 0.0092, 0.0728, 0.0140, Some(9.1), None),
        ],
        [
            (0.0211, 0.0461, 0.0534, 0.1077, None, Some(13.5)),
            (0.0166, 0.0527, 0.0255, 0.1349, None, Some(16.7)),
            (0.0092, 0.0182, 0.0080, 0.0459, None, Some(2.7)),
            (0.0308, 0.0275, 0.0307, 0.0565, None, Some(20.1)),
        ],
        [
            (0.0301, 0.0214, 0.0614, 0.0542, Some(12.9), Some(6.9)),
            (0.0370, 0.0354, 0.0947, 0.1076, Some(8.4), Some(26.4)),
            (0.0192, 0.0142, 0.0431, 0.0286, Some(-0.3), Some(9.4)),
            (0.0270, 0.0152, 0.0670, 0.0363, Some(14.8), Some(13.7)),
        ],
        [
            (0.0553, 0.2545, 0.1148, 0.0541, Some(22.8), Some(41.3)),
            (0.0554, 0.0389, 0.1408, 0.1023, Some(51.9), Some(48.8)),
            (0.0248, 0.0213, 0.0436, 0.0462, Some(-10.7), Some(5.1)),
            (0.0230, 0.0131, 0.0767, 0.0249, Some(18.2), Some(18.6)),
        ],
        [
            (0.0277, 0.0440, 0.0571, 0.1058, Some(35.2), Some(11.9)),
            (0.0407, 0.0481, 0.1049, 0.1213, Some(31.7), Some(39.8)),
            (0.0217, 0.0199, 0.0459, 0.0463, Some(6.6), Some(-1.1)),
            (0.0306, 0.0129, 0.0669, 0.0331, Some(15.8), Some(22.2)),
        ],
    ];
    let mut rows = Vec::with_capacity(20);
    for (e, experiment) in Experiment::ALL.iter().enumerate() {
        for (c, control) in CarrControl::TABLE4.iter().enumerate() {
            let (rx, ry, px, py, ox, oy) = ROWS[e][c];
            rows.push(Table4Row {
                experiment: *experiment,
                controller: control.name(),
                rmse: [rx, ry],
                peak: [px, py],
                overshoot: [ox, oy],
            });
        }
    }
    rows
}

/// What [`table4`] runs.
#[derive(Clone, Debug, PartialEq)]
pub struct Table4Options {
    /// The models' source (identified once for the whole table).
    pub models: ModelSource,
    /// The controllers, in the row order wanted.
    pub controllers: Vec<CarrControl>,
    /// Every other field of the runs (its experiment, control and models are replaced).
    pub base: CarrSetup,
}

impl Default for Table4Options {
    fn default() -> Self {
        Table4Options {
            models: ModelSource::Identified,
            controllers: CarrControl::TABLE4.to_vec(),
            base: CarrSetup::default(),
        }
    }
}

/// Table 4 on the simulated CARR.
#[derive(Clone, Debug)]
pub struct Table4 {
    /// The identification, when the models were identified.
    pub identification: Option<Identification>,
    /// The models the MPCs used.
    pub models: CarrModels,
    /// One row per experiment and controller, experiments in Table 3's order.
    pub rows: Vec<Table4Row>,
}

impl Table4 {
    /// The rows as a Markdown table, angles in rad, each value followed by paper B's
    /// hardware value in brackets where the paper has the row.
    pub fn markdown(&self) -> String {
        use std::fmt::Write;
        fn os(o: Option<f64>) -> String {
            o.map_or_else(|| "N/A".to_string(), |v| format!("{v:.1}"))
        }
        let mut out = String::from(
            "| experiment | controller | RMSE x | RMSE y | peak x | peak y | OS x % | OS y % |\n\
             |---|---|---|---|---|---|---|---|\n",
        );
        for r in &self.rows {
            let p = r.paper();
            let cell = |ours: String, paper: Option<String>| match paper {
                Some(v) => format!("{ours} [{v}]"),
                None => ours,
            };
            let num = |v: f64, g: fn(&Table4Row) -> f64| {
                cell(
                    format!("{v:.4}"),
                    p.as_ref().map(|p| format!("{:.4}", g(p))),
                )
            };
            let pct = |v: Option<f64>, g: fn(&Table4Row) -> Option<f64>| {
                cell(os(v), p.as_ref().map(|p| os(g(p))))
            };
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} | {} | {} |",
                r.experiment.name(),
                r.controller,
                num(r.rmse[0], |p| p.rmse[0]),
                num(r.rmse[1], |p| p.rmse[1]),
                num(r.peak[0], |p| p.peak[0]),
                num(r.peak[1], |p| p.peak[1]),
                pct(r.overshoot[0], |p| p.overshoot[0]),
                pct(r.overshoot[1], |p| p.overshoot[1]),
            );
        }
        out
    }
}

/// Runs Table 3's five experiments under every controller of `options` and returns
/// Table 4's rows (angles in rad). The models are identified (or taken) once.
pub fn table4(options: &Table4Options) -> Result<Table4, SetupError> {
    let (identification, models) = match options.models {
        ModelSource::Identified => {
            let id = identify(&IdentificationSetup::default())?;
            let m = id.models();
            (Some(id), m)
        }
        other => (None, other.resolve()?),
    };
    let mut rows = Vec::new();
    for experiment in Experiment::ALL {
        for control in &options.controllers {
            let setup = CarrSetup {
                experiment,
                control: *control,
                models: ModelSource::Given(models),
                ..options.base
            };
            let r = run_carr(&setup)?;
            rows.push(Table4Row::from_metrics(
                experiment,
                control.name(),
                &r.metrics,
            ));
        }
    }
    Ok(Table4 {
        identification,
        models,
        rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn identified() -> Identification {
        identify(&IdentificationSetup::default()).unwrap()
    }

    #[test]
    fn identification_fits_the_excitation_data() {
        // Paper B's 2 V signal drives the simulated muscles over most of their scaled
        // range, where the plant is far from linear: the fit is rough but useful.
        let id = identified();
        let signal = id.data.signal_rms();
        for i in 0..MUSCLES {
            assert!(signal[i] > 2.0, "muscle {i}: signal rms {}", signal[i]);
            assert!(
                id.single.rmse[i] < 0.35 * signal[i],
                "muscle {i}: {} vs {}",
                id.single.rmse[i],
                signal[i]
            );
        }
        for (fit, muscles) in [(&id.upper, [0, 1]), (&id.lower, [2, 3])] {
            for i in muscles {
                assert!(fit.rmse[i] < 0.35 * signal[i], "{fit:?}");
            }
        }
        // Fitness is the sum of the fitted muscles' RMSEs (paper B's fitness).
        let sum: f64 = id.single.rmse.iter().sum();
        assert!((sum - id.single.fitness).abs() < 1e-9 * sum);
        // A smaller swing, inside the experiments' range, is nearly linear.
        let small = identify(&IdentificationSetup {
            excitation: Excitation {
                amplitude: 0.4,
                ..IdentificationSetup::default().excitation
            },
            ..IdentificationSetup::default()
        })
        .unwrap();
        let signal = small.data.signal_rms();
        for i in 0..MUSCLES {
            assert!(
                small.single.rmse[i] < 0.15 * signal[i],
                "{:?}",
                small.single
            );
        }
        // Both fits see the plant's static gain rise at small swings (it stiffens
        // towards the range's ends).
        assert!(small.single.model.dc_gain() > id.single.model.dc_gain());
    }

    #[test]
    fn mpc_single_tracks_the_x_axis_experiment_within_the_valve_range() {
        let r = run_carr(&CarrSetup {
            models: ModelSource::Given(identified().models()),
            ..CarrSetup::default()
        })
        .unwrap();
        assert_eq!(r.solver_failures, 0);
        assert_eq!(r.t.len(), 2000); // 5 wavelengths of 20 s at 20 Hz
        let [x, y] = r.metrics;
        assert!(x.rmse < 0.01, "{x:?}"); // rad; 5 % of the 0.2 rad amplitude
        assert!(y.rmse < 0.002 && y.overshoot.is_none(), "{y:?}");
        assert!(x.overshoot.is_some_and(|o| o.abs() < 10.0), "{x:?}");
        assert!(r.u.iter().flatten().all(|v| (0.0..=10.0).contains(v)));
    }

    #[test]
    fn a_nan_from_an_encoder_never_reaches_a_valve() {
        let carr = Carr::default();
        let x0 = carr.equilibrium(&[OPERATING_VOLTAGE; MUSCLES]).unwrap();
        let length_op = scaled_lengths(&carr, &LengthScale::default(), &carr.measure(&x0));
        for control in [
            CarrControl::MpcSingle,
            CarrControl::MpcDual,
            CarrControl::Pid,
            CarrControl::PidPaperGains,
            CarrControl::Ilc,
        ] {
            let setup = CarrSetup {
                control,
                models: ModelSource::Table2,
                ..CarrSetup::default()
            };
            let mut buffers = ilc_buffers(&setup);
            let mut c =
                CarrController::new(&setup, &CarrModels::TABLE2, length_op, &mut buffers).unwrap();
            let good = Vector2::new(0.01, -0.01);
            let mut t = 0.0;
            for y in [
                good,
                Vector2::new(f64::NAN, 0.0),
                Vector2::new(0.0, f64::INFINITY),
                Vector2::new(f64::NAN, f64::NAN),
                good,
            ] {
                let d = c.step(t, &y);
                assert!(
                    d.u.iter()
                        .all(|v| v.is_finite() && (0.0..=10.0).contains(v)),
                    "{control:?} {y:?}: {:?}",
                    d.u
                );
                t += setup.dt_control;
            }
            // Back on good data the MPC solves again.
            assert!(c.step(t, &good).optimal, "{control:?}");
        }
    }

    #[test]
    fn bad_setups_name_the_field() {
        let err = |s: CarrSetup| run_carr(&s).unwrap_err().to_string();
        assert!(err(CarrSetup {
            dt_control: 0.0,
            models: ModelSource::Table2,
            ..CarrSetup::default()
        })
        .starts_with("dt_control"));
        assert!(err(CarrSetup {
            models: ModelSource::Given(CarrModels {
                upper: PamLinear::from_array([0.5, 0.1, f64::NAN]),
                ..CarrModels::TABLE2
            }),
            ..CarrSetup::default()
        })
        .starts_with("models"));
        assert!(err(CarrSetup {
            mpc_r: -1.0,
            models: ModelSource::Table2,
            ..CarrSetup::default()
        })
        .starts_with("mpc_r"));
        let id = identify(&IdentificationSetup {
            excitation: Excitation {
                amplitude: 6.0,
                ..IdentificationSetup::default().excitation
            },
            ..IdentificationSetup::default()
        });
        assert!(id.unwrap_err().to_string().starts_with("excitation"));
    }

    #[test]
    fn ilc_learns_one_wavelength_and_is_scored_after_it() {
        // p from the model identified on the simulated plant (Table 2's static gain is
        // five times too small for it, and its p diverges).
        let setup = CarrSetup {
            control: CarrControl::IlcRetuned,
            models: ModelSource::Given(identified().models()),
            ..CarrSetup::default()
        };
        assert_eq!(setup.wavelengths(), 6);
        assert_eq!(setup.metrics_start(), 20.0);
        let r = run_carr(&setup).unwrap();
        assert_eq!(r.t.len(), 2400);
        // The scored wavelengths beat the first, open-loop one at the operating point.
        let first = r.axis_metrics(0.0)[0].rmse;
        assert!(
            r.metrics[0].rmse < 0.5 * first,
            "{:?} vs {first}",
            r.metrics
        );
        let rapid = CarrSetup {
            experiment: Experiment::RapidX,
            ..setup
        };
        assert_eq!((rapid.wavelengths(), rapid.metrics_start()), (12, 20.0));
    }

    #[test]
    fn the_log_round_trips() {
        let r = run_carr(&CarrSetup {
            models: ModelSource::Table2,
            ..CarrSetup::default()
        })
        .unwrap();
        let path = std::env::temp_dir().join(format!("softctl-carr-{}.mcap", std::process::id()));
        r.write_mcap(&path).unwrap();
        let state = crate::log::read_topic(&path, "/carr/state").unwrap();
        assert_eq!(state.len(), r.t.len());
        let k = 321;
        assert!((state[k].0 - r.t[k]).abs() < 1e-9);
        assert_eq!(state[k].1["theta_x_rad"], r.x[k][0]);
        assert_eq!(state[k].1["p4_pa"], r.x[k][7]);
        let meas = crate::log::read_topic(&path, "/carr/measurement").unwrap();
        assert_eq!(meas[k].1["theta_y_rad"], r.y[k][1]);
        assert_eq!(meas[k].1["length3_scaled"], r.measured_length[k][2]);
        let reference = crate::log::read_topic(&path, "/carr/reference").unwrap();
        assert_eq!(reference[k].1["theta_x_rad"], r.reference[k][0]);
        let input = crate::log::read_topic(&path, "/carr/input").unwrap();
        assert_eq!(input.len(), r.t.len());
        assert_eq!(input[k].1["v2_v"], r.u[k][1]);
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn the_table_prints_the_paper_values_beside_ours() {
        let t = Table4 {
            identification: None,
            models: CarrModels::TABLE2,
            rows: vec![Table4Row {
                rmse: [0.001, 0.002],
                ..paper_table4()[2].clone()
            }],
        };
        let md = t.markdown();
        assert!(
            md.contains("| X axis | MPC single | 0.0010 [0.0294] | 0.0020 [0.0112] |"),
            "{md}"
        );
        assert!(md.contains("8.6 [8.6] | N/A [N/A] |"), "{md}");
    }

    #[test]
    fn the_paper_table_has_its_twenty_rows() {
        let rows = paper_table4();
        assert_eq!(rows.len(), 20);
        assert_eq!(rows[0].controller, "PID");
        assert_eq!(rows[0].overshoot, [Some(10.4), None]);
        assert_eq!(rows[10].rmse, [0.0192, 0.0142]); // X and Y axes, MPC single
        let ours = Table4Row {
            rmse: [0.0; 2],
            ..rows[19].clone()
        };
        assert_eq!(ours.paper().unwrap().peak, [0.0669, 0.0331]);
    }
}
