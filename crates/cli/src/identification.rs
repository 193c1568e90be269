//! Paper B's identification (Eq 8–10) on the simulated CARR.
//!
//! The truth plant ([`softctl_plant::carr::Carr`]) is driven open loop with the paper's
//! signal — a sine of 2 V at 0.05 Hz, twice, into the upper pair and inverted into the
//! lower pair — around [`OPERATING_VOLTAGE`], starting at rest at that operating point's
//! equilibrium. The four muscles' scaled lengths are computed as the hardware computes
//! them: encoder angles (with noise) → inverse kinematics (Eq 1–4) → [`LengthScale`].
//! They are recorded at [`IdentificationSetup::dt`] and Eq 8 is fitted with
//! `identify_single` (one model for four) and `identify_dual` (upper and lower pairs),
//! by the swarm [`SwarmBudget`] names: by default constriction coefficients at
//! 50 × 300 (a labelled departure: paper B's `W = 0.9`, `C₁ = C₂ = 2` at 50 × 20 do
//! not converge even on noise-free Eq 8 data; they stay selectable as `Paper`).
//!
//! Eq 8 (`ẍ + P₁x + P₂ẋ = P₃U`) has no offset: its equilibrium for `U = 5 V` is
//! `5 P₃/P₁`, whereas the real muscle's scaled length at 5 V is whatever the mechanism
//! makes it (5.0 here by the scale's construction, but the local gain around it is not
//! 1). A practitioner models the *deviations* around the operating point,
//! `x̃ = x − x_op`, `Ũ = U − U_op`, which is what [`IdentificationSetup::deviations`]
//! does by default; `false` fits the absolute signals as the paper's text reads.

use crate::metrics::rms_error;
use nalgebra::Vector2;
use softctl_adapt::identify::{
    identify_dual, identify_single, Excitation, IdentifySettings, MuscleRecord, Recording,
};
use softctl_adapt::pso::{Bounds, PsoSettings};
use softctl_adapt::stacks::carr::{scaled_lengths, OPERATING_VOLTAGE};
use softctl_plant::carr::{Carr, LengthScale, MUSCLES};
use softctl_plant::noise::SensorNoise;
use softctl_plant::pam_linear::PamLinear;
use softctl_plant::{simulate_hold, Measured};

/// Why the identification cannot run.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// A setting is out of range; the message starts with its name.
    #[error("{0}")]
    Invalid(String),
    /// The truth plant has no equilibrium at the operating voltage.
    #[error("operating point: the plant has no equilibrium at {0} V")]
    Equilibrium(f64),
    /// The fit refused its data.
    #[error("identification: {0}")]
    Fit(softctl_adapt::AdaptError),
}

fn invalid(field: &str, message: impl Into<String>) -> IdentifyError {
    IdentifyError::Invalid(format!("{field}: {}", message.into()))
}

fn finite_positive(field: &str, v: f64) -> Result<(), IdentifyError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("must be finite and > 0, got {v}")))
    }
}

fn finite_non_negative(field: &str, v: f64) -> Result<(), IdentifyError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("must be finite and ≥ 0, got {v}")))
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

    /// The four muscles' models: the single one for all, or (`dual`) upper for PAMs
    /// 1–2 and lower for 3–4.
    pub fn per_muscle(&self, dual: bool) -> [PamLinear; MUSCLES] {
        if dual {
            [self.upper, self.upper, self.lower, self.lower]
        } else {
            [self.single; MUSCLES]
        }
    }
}

/// The swarm: its coefficients and budget.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SwarmBudget {
    /// Paper B's swarm: `W = 0.9`, `C₁ = C₂ = 2`, 50 particles × 20 iterations. It
    /// does not converge, even on noise-free Eq 8 data (`softctl reproduce identify`).
    Paper,
    /// Paper B's coefficients with 100 particles × 200 iterations (twenty times the
    /// paper's evaluations).
    Large,
    /// The controllers' default, a departure from paper B: Clerc–Kennedy constriction
    /// coefficients (`W = 0.7298`, `C₁ = C₂ = 1.49618`), 50 particles × 300
    /// iterations, the smallest budget tried that recovers Table 2 within 1 % on
    /// noise-free Eq 8 data for every seed.
    Converging,
}

impl SwarmBudget {
    /// `(particles, iterations)`.
    pub fn size(self) -> (usize, usize) {
        match self {
            SwarmBudget::Paper => (50, 20),
            SwarmBudget::Large => (100, 200),
            SwarmBudget::Converging => (50, 300),
        }
    }

    /// The swarm's coefficients (and its iterations).
    pub fn pso(self) -> PsoSettings {
        let (_, iterations) = self.size();
        let base = match self {
            SwarmBudget::Paper | SwarmBudget::Large => PsoSettings::default(),
            SwarmBudget::Converging => PsoSettings::constriction(),
        };
        PsoSettings { iterations, ..base }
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
            budget: SwarmBudget::Converging,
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
    pub fn validate(&self) -> Result<(), IdentifyError> {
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
pub fn record_excitation(
    carr: &Carr,
    setup: &IdentificationSetup,
) -> Result<ExcitationData, IdentifyError> {
    setup.validate()?;
    let scale = LengthScale::default();
    let e = setup.excitation;
    let mut x = carr
        .equilibrium(&[e.offset; MUSCLES])
        .ok_or(IdentifyError::Equilibrium(e.offset))?;
    let length_op = scaled_lengths(carr, &scale, &carr.measure(&x));
    let samples = (e.duration() / setup.dt).round() as usize;
    let mut noise = SensorNoise::new(Vector2::repeat(setup.encoder_noise_rad), setup.noise_seed);
    let mut length: [Vec<f64>; MUSCLES] = Default::default();
    let mut voltage: [Vec<f64>; MUSCLES] = Default::default();
    for k in 0..samples {
        let t = k as f64 * setup.dt;
        let y = noise.corrupt(&carr.measure(&x));
        let u = softctl_plant::Plant::saturate(carr, &nalgebra::Vector4::from(e.voltages(t)));
        let l = scaled_lengths(carr, &scale, &y);
        for i in 0..MUSCLES {
            length[i].push(l[i]);
            voltage[i].push(u[i]);
        }
        x = simulate_hold(carr, t, &x, &u, setup.dt, setup.substeps);
    }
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
pub fn identify(carr: &Carr, setup: &IdentificationSetup) -> Result<Identification, IdentifyError> {
    let data = record_excitation(carr, setup)?;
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
    let settings = IdentifySettings {
        pso: PsoSettings {
            seed: setup.swarm_seed,
            ..setup.budget.pso()
        },
        bounds: setup.bounds,
    };
    let (single, dual) = match setup.budget {
        SwarmBudget::Paper | SwarmBudget::Converging => (
            identify_single::<50, 4>(&all, &settings),
            identify_dual::<50>(&upper, &lower, &settings),
        ),
        SwarmBudget::Large => (
            identify_single::<100, 4>(&all, &settings),
            identify_dual::<100>(&upper, &lower, &settings),
        ),
    };
    let (single, dual) = (
        single.map_err(IdentifyError::Fit)?,
        dual.map_err(IdentifyError::Fit)?,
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
