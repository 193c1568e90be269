//! Paper B's experiments on the simulated compliant ankle rehabilitation robot (CARR):
//! four SISO controllers (one per muscle, `softctl_adapt::stacks::carr`) on Table 3's
//! experiments, with Table 4's metrics; the MPCs' Eq 8 models identified by PSO on the
//! truth plant first ([`crate::identification`]), or Table 2's.
//!
//! # Sample time
//! Paper B does not give it. The default is 0.05 s (20 Hz, assumed): the MPC's T = 10
//! steps then cover 0.5 s, five times the regulators' assumed 0.1 s lag, and a 0.05 Hz
//! wavelength holds 400 ILC samples. The plant runs by RK4 at 1 kHz, the encoders
//! have 5e-4 rad of noise (assumed, a 12-bit encoder's step).
//!
//! # Experiments (Table 3) and metrics (Table 4)
//! `reference.kind = "table3"` with `experiment`. Metrics are taken on the measured
//! angles (encoder noise included), per axis: RMSE, peak error, percentage overshoot
//! (NaN for an axis held at 0, the paper's N/A); the ILC's first 1 (2 for the rapid
//! experiments) wavelengths are left out.
//!
//! # Defaults of the controllers
//! MPC: q = 1, r = 20 (paper B). PID: retuned by the IMC rule on the single Eq 8
//! model with λ = 0.3 s (assumed: three regulator lags, slow enough that the
//! unmodelled lag and the footplate's mode do not destabilise the loop at 20 Hz);
//! `pid-paper-gains`: paper B's printed gains read in seconds. ILC: p = 20 (paper B);
//! `ilc-retuned`: half the inverse static gain of the single model, `p = 0.5 P₁/P₃`
//! (assumed: the classical convergence condition `|1 − p g| < 1` at low frequency,
//! with margin for the unmodelled lag).
//!
//! # What the simulated plant shows (honest differences from the hardware)
//! - The truth plant's linkage stiffness is calibrated so that paper B's pipeline finds
//!   Table 2's single-model static gain: `P₃/P₁ ≈ 0.86` per V against 0.81, fit RMSE
//!   0.14 (11 % of the signal, RMS 1.23). `P₁` stays on the box's 100 s⁻² bound: the
//!   0.05 Hz excitation fixes the gain and the phase at one frequency, so Table 2's
//!   `ω_n` (0.74 rad/s) cannot be recovered; upper and lower fits agree because the
//!   simulated CARR is symmetric, unlike the hardware.
//! - With the identified model and the disturbance estimate both MPCs track to a few
//!   mrad and beat the retuned PID on every moving axis; PID with the paper's gains
//!   read in seconds (T_i = 9 ms < the 50 ms sample) limit-cycles, and ILC with
//!   `p = 20` diverges (`p·g ≈ 17`); with `p = 0.5 P₁/P₃` it learns, except on the slow
//!   axis of the rapid experiments, whose setpoint flips sign from one (fast-axis)
//!   iteration to the next.
//!
//! Topics: `/carr/state` (`theta_x_rad`, `theta_y_rad`, `omega_x_rad_s`,
//! `omega_y_rad_s`, `p1_pa` … `p4_pa`, `payload_kg` = 0), `/carr/measurement`,
//! `/carr/reference` (desired angles), `/carr/input` (`v1_v` … `v4_v`),
//! `/carr/controller` (set-point and measured scaled lengths, solver status).

use super::{
    duration, non_negative, positive, rates, sink_and_run, unused, Check, Metrics, RunError,
    RunOptions, RunOutput,
};
use crate::engine::{self, Timing, Topic};
use crate::identification::{identify, CarrModels, IdentificationSetup, SwarmBudget};
use crate::scenario::{
    Budget, ControllerKind, Experiment, FieldError, ModelSource, ReferenceKind, ScenarioFile,
};
use nalgebra::{SVector, Vector2};
use softctl_adapt::pid::{IsaGains, PAPER_B_TUNING};
use softctl_adapt::reference::Sine;
use softctl_adapt::stacks::carr::{
    scaled_lengths, CarrSettings, CarrStack, CarrStatus, MuscleControl, OPERATING_VOLTAGE,
};
use softctl_adapt::Telemetry;
use softctl_plant::carr::{Carr, LengthScale, MUSCLES};
use softctl_plant::noise::SensorNoise;
use softctl_plant::pam_linear::PamLinear;
use softctl_plant::Measured;
use std::sync::Mutex;

/// A CARR scenario, checked and built.
#[derive(Clone, Debug)]
pub struct Prepared {
    plant: Carr,
    x0: SVector<f64, 8>,
    stack: Box<CarrStack<Vec<f64>>>,
    controller: &'static str,
    /// The Eq 8 models the controllers were built from.
    pub models: ModelsUsed,
    reference: Sine<2>,
    timing: Timing,
    noise: f64,
    metrics_start: f64,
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

/// The controller's display name (Table 4's).
pub fn display_name(kind: ControllerKind) -> &'static str {
    match kind {
        ControllerKind::Pid => "PID",
        ControllerKind::PidPaperGains => "PID (paper gains)",
        ControllerKind::Ilc => "ILC",
        ControllerKind::IlcRetuned => "ILC (retuned p)",
        ControllerKind::MpcSingle => "MPC single",
        _ => "MPC dual",
    }
}

/// The Eq 8 models a CARR run used, with the identification's fit where they were
/// identified.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelsUsed {
    /// The models.
    pub models: CarrModels,
    /// Mean RMSE over the muscles of the single, upper and lower fits (scaled length
    /// units), and the RMS of the recorded signal around the operating point; `None`
    /// for models that were not identified here.
    pub fit: Option<([f64; 3], f64)>,
}

/// Identifications already run in this process, by truth plant and swarm (a Table 4
/// set identifies once, as the paper did).
static IDENTIFIED: Mutex<Vec<(String, ModelsUsed)>> = Mutex::new(Vec::new());

fn models(file: &ScenarioFile, truth: &Carr) -> Result<ModelsUsed, RunError> {
    let given = |models| ModelsUsed { models, fit: None };
    let loc = |e: FieldError| RunError::from(file.locate(e));
    let section = file.scenario.controller.models.clone().unwrap_or_default();
    let check = |key: &str, p: [f64; 3]| -> Check<PamLinear> {
        let m = PamLinear::from_array(p);
        let ok = p.iter().all(|v| v.is_finite() && *v >= 0.0) && m.p3 > 0.0;
        if ok {
            Ok(m)
        } else {
            Err(FieldError::new(
                key,
                format!("P₁, P₂ ≥ 0 and P₃ > 0, all finite; got {p:?}"),
            ))
        }
    };
    match section.source {
        ModelSource::Given => {
            let get = |key: &str, v: Option<[f64; 3]>| -> Check<PamLinear> {
                check(
                    key,
                    v.ok_or_else(|| {
                        FieldError::new(key, "missing: given models need single, upper and lower")
                    })?,
                )
            };
            Ok(given(CarrModels {
                single: get("controller.models.single", section.single).map_err(loc)?,
                upper: get("controller.models.upper", section.upper).map_err(loc)?,
                lower: get("controller.models.lower", section.lower).map_err(loc)?,
            }))
        }
        source => {
            for (present, key) in [
                (section.single.is_some(), "controller.models.single"),
                (section.upper.is_some(), "controller.models.upper"),
                (section.lower.is_some(), "controller.models.lower"),
            ] {
                unused(present, key, "unless source = \"given\"").map_err(loc)?;
            }
            if source == ModelSource::Table2 {
                return Ok(given(CarrModels::TABLE2));
            }
            let setup = IdentificationSetup {
                budget: match section.budget.unwrap_or_default() {
                    Budget::Paper => SwarmBudget::Paper,
                    Budget::Large => SwarmBudget::Large,
                    Budget::Converging => SwarmBudget::Converging,
                },
                swarm_seed: section
                    .swarm_seed
                    .unwrap_or(IdentificationSetup::default().swarm_seed),
                ..IdentificationSetup::default()
            };
            let key = format!("{truth:?}{setup:?}");
            if let Some((_, m)) = IDENTIFIED
                .lock()
                .ok()
                .and_then(|c| c.iter().find(|(k, _)| *k == key).cloned())
            {
                return Ok(m);
            }
            let id = identify(truth, &setup)
                .map_err(|e| RunError::Runtime(format!("{}: {e}", file.file_name())))?;
            let mean = |r: &[f64; MUSCLES]| {
                let v: Vec<f64> = r.iter().copied().filter(|v| v.is_finite()).collect();
                v.iter().sum::<f64>() / v.len() as f64
            };
            let signal = id.data.signal_rms();
            let m = ModelsUsed {
                models: id.models(),
                fit: Some((
                    [
                        mean(&id.single.rmse),
                        mean(&id.upper.rmse),
                        mean(&id.lower.rmse),
                    ],
                    mean(&signal),
                )),
            };
            if let Ok(mut c) = IDENTIFIED.lock() {
                c.push((key, m));
            }
            Ok(m)
        }
    }
}

fn truth(file: &ScenarioFile) -> Check<Carr> {
    let s = &file.scenario;
    let p = &s.plant;
    for (present, key) in [
        (p.payload_kg.is_some(), "plant.payload_kg"),
        (p.payload_lb.is_some(), "plant.payload_lb"),
        (
            p.stiffness_nm_per_rad.is_some(),
            "plant.stiffness_nm_per_rad",
        ),
        (p.link_mass_kg.is_some(), "plant.link_mass_kg"),
        (p.tip_distance_m.is_some(), "plant.tip_distance_m"),
        (!s.model.is_empty(), "model"),
        (!s.events.is_empty(), "events"),
        (s.noise.angle_deg.is_some(), "noise.angle_deg"),
        (s.noise.pressure_psi.is_some(), "noise.pressure_psi"),
        (s.controller.mrac.is_some(), "controller.mrac"),
        (s.controller.rls.is_some(), "controller.rls"),
        (s.controller.estimate.is_some(), "controller.estimate"),
    ] {
        unused(present, key, "by the CARR")?;
    }
    let mut carr = Carr::default();
    let c = &mut carr.params;
    if let Some(v) = p.regulator_tau_s {
        c.regulator_tau = positive("plant.regulator_tau_s", v)?;
    }
    if let Some(v) = p.linkage_stiffness_nm_per_rad {
        c.linkage_stiffness = non_negative("plant.linkage_stiffness_nm_per_rad", v)?;
    }
    if let Some(v) = p.damping_nms_per_rad {
        c.damping = non_negative("plant.damping_nms_per_rad", v)?;
    }
    if let Some(v) = p.footplate_inertia_kg_m2 {
        let j = positive("plant.footplate_inertia_kg_m2", v)?;
        c.inertia = Vector2::new(j, j);
    }
    if let Some(v) = p.friction_nm {
        c.friction = non_negative("plant.friction_nm", v)?;
    }
    Ok(carr)
}

/// Checks the scenario and builds its plant, controller and reference (identifying
/// the models on the truth plant first where the scenario says so).
pub fn prepare(file: &ScenarioFile) -> Result<Prepared, RunError> {
    let loc = |e: FieldError| RunError::from(file.locate(e));
    super::upper_limits(file).map_err(loc)?;
    let s = &file.scenario;
    let c = &s.controller;
    let kind = c.kind;
    let ilc = matches!(kind, ControllerKind::Ilc | ControllerKind::IlcRetuned);
    if !matches!(
        kind,
        ControllerKind::Pid
            | ControllerKind::PidPaperGains
            | ControllerKind::Ilc
            | ControllerKind::IlcRetuned
            | ControllerKind::MpcSingle
            | ControllerKind::MpcDual
    ) {
        return Err(loc(FieldError::new(
            "controller.kind",
            format!(
                "`{}` is not a CARR controller (pid, pid-paper-gains, ilc, ilc-retuned, mpc-single, mpc-dual)",
                kind.name()
            ),
        )));
    }
    let plant = truth(file).map_err(loc)?;
    let (dt, substeps) = rates(file, 0.05).map_err(loc)?;
    let sensor_substeps = super::sensor_substeps(file, dt, substeps, false).map_err(loc)?;
    let r = &s.reference;
    let experiment = (|| -> Check<Experiment> {
        if r.kind != ReferenceKind::Table3 {
            return Err(FieldError::new(
                "reference.kind",
                "the CARR runs paper B's Table 3 experiments: kind = \"table3\"",
            ));
        }
        for (present, key) in [
            (r.goals_deg.is_some(), "reference.goals_deg"),
            (r.hold_s.is_some(), "reference.hold_s"),
            (r.amplitude_deg.is_some(), "reference.amplitude_deg"),
            (r.frequency_hz.is_some(), "reference.frequency_hz"),
        ] {
            unused(present, key, "by a Table 3 experiment")?;
        }
        r.experiment.ok_or_else(|| {
            FieldError::new("reference.experiment", "missing: which Table 3 experiment")
        })
    })()
    .map_err(loc)?;
    let wavelength = experiment.wavelength();
    if dt > wavelength / 20.0 {
        return Err(loc(FieldError::new(
            "rates.control_dt_s",
            "must give at least 20 samples per wavelength",
        )));
    }
    let learning = if ilc {
        experiment.ilc_learning_wavelengths()
    } else {
        0
    };
    let wavelengths = match r.wavelengths {
        Some(0) => return Err(loc(FieldError::new("reference.wavelengths", "must be ≥ 1"))),
        Some(n) => n,
        None => experiment.wavelengths() + learning,
    };
    let (length, ticks) = duration(file, wavelengths as f64 * wavelength, dt).map_err(loc)?;
    let noise =
        non_negative("noise.encoder_rad", s.noise.encoder_rad.unwrap_or(5e-4)).map_err(loc)?;
    let metrics_start = match s.metrics.start_s {
        Some(_) => super::metrics_start(file, length).map_err(loc)?,
        None => learning as f64 * wavelength,
    };
    // Controller keys that do not fit the kind.
    (|| -> Check<()> {
        let mpc = matches!(kind, ControllerKind::MpcSingle | ControllerKind::MpcDual);
        unused(c.mpc.is_some() && !mpc, "controller.mpc", "by PID or ILC")?;
        unused(
            c.pid.is_some() && kind != ControllerKind::Pid,
            "controller.pid",
            "by this controller",
        )?;
        unused(
            c.ilc.is_some() && !ilc,
            "controller.ilc",
            "by this controller",
        )?;
        Ok(())
    })()
    .map_err(loc)?;
    let used = models(file, &plant)?;
    let models = used.models;
    let control = (|| -> Check<MuscleControl> {
        Ok(match kind {
            ControllerKind::Pid => {
                let p = c.pid.clone().unwrap_or_default();
                unused(
                    p.kc_psi_per_rad.is_some(),
                    "controller.pid.kc_psi_per_rad",
                    "by the CARR (use kc)",
                )?;
                let lambda = positive("controller.pid.lambda_s", p.lambda_s.unwrap_or(0.3))?;
                let imc = imc_pid(&models.single, lambda);
                MuscleControl::Pid(IsaGains {
                    kc: super::finite("controller.pid.kc", p.kc.unwrap_or(imc.kc))?,
                    ti: match p.ti_s {
                        Some(t) => positive("controller.pid.ti_s", t)?,
                        None => imc.ti,
                    },
                    td: non_negative("controller.pid.td_s", p.td_s.unwrap_or(imc.td))?,
                })
            }
            ControllerKind::PidPaperGains => MuscleControl::Pid(PAPER_B_TUNING),
            ControllerKind::Ilc | ControllerKind::IlcRetuned => {
                let default = if kind == ControllerKind::Ilc {
                    20.0
                } else {
                    0.5 * models.single.p1 / models.single.p3
                };
                let gain = c.ilc.as_ref().and_then(|i| i.gain).unwrap_or(default);
                MuscleControl::Ilc {
                    gain: super::finite("controller.ilc.gain", gain)?,
                }
            }
            _ => {
                let m = c.mpc.clone().unwrap_or_default();
                if let Some(n) = m.horizon {
                    if n != softctl_adapt::stacks::carr::HORIZON {
                        return Err(FieldError::new(
                            "controller.mpc.horizon",
                            format!("the CARR's MPC is built for paper B's T = 10, got {n}"),
                        ));
                    }
                }
                for (present, key) in [
                    (
                        m.control_horizon.is_some(),
                        "controller.mpc.control_horizon",
                    ),
                    (m.q_terminal.is_some(), "controller.mpc.q_terminal"),
                    (m.r_per_psi2.is_some(), "controller.mpc.r_per_psi2"),
                    (
                        m.r_delta_per_psi2.is_some(),
                        "controller.mpc.r_delta_per_psi2",
                    ),
                    (m.du_max_psi.is_some(), "controller.mpc.du_max_psi"),
                    (m.soft_linear.is_some(), "controller.mpc.soft_linear"),
                    (m.soft_quadratic.is_some(), "controller.mpc.soft_quadratic"),
                    (m.split.is_some(), "controller.mpc.split"),
                    (
                        m.recondense_tolerance.is_some(),
                        "controller.mpc.recondense_tolerance",
                    ),
                ] {
                    unused(present, key, "by the CARR's MPC (q, r)")?;
                }
                MuscleControl::Mpc {
                    models: models.per_muscle(kind == ControllerKind::MpcDual),
                    q: non_negative("controller.mpc.q", m.q.unwrap_or(1.0))?,
                    r: positive("controller.mpc.r", m.r.unwrap_or(20.0))?,
                    max_iter: super::max_iter(
                        &m,
                        softctl_mpc::ActiveSetSettings::default().max_iter,
                    )?,
                }
            }
        })
    })()
    .map_err(loc)?;
    let x0 = plant
        .equilibrium(&[OPERATING_VOLTAGE; MUSCLES])
        .ok_or_else(|| {
            RunError::Runtime(format!(
                "{}: the plant has no equilibrium at {OPERATING_VOLTAGE} V",
                file.file_name()
            ))
        })?;
    let scale = LengthScale::default();
    let length_op = scaled_lengths(&plant, &scale, &plant.measure(&x0));
    let settings = CarrSettings {
        carr: plant,
        scale,
        dt,
        length_op,
        control,
    };
    let buffers = ilc.then(|| {
        let n = (wavelength / dt).round() as usize;
        core::array::from_fn(|_| (vec![OPERATING_VOLTAGE; n], vec![0.0; n]))
    });
    let stack = CarrStack::new(&settings, buffers)
        .map_err(|e| loc(FieldError::new("controller", e.to_string())))?;
    let (fx, ax, fy, ay) = experiment.waves();
    Ok(Prepared {
        plant,
        x0,
        stack: Box::new(stack),
        controller: display_name(kind),
        models: used,
        reference: Sine::new([ax, ay], [fx, fy]),
        timing: Timing {
            dt_control: dt,
            substeps,
            sensor_substeps,
            ticks,
        },
        noise,
        metrics_start,
    })
}

/// The prepared scenario's controller, for a loop the caller runs.
pub fn controller(prepared: Prepared) -> Box<dyn super::AnyController> {
    Box::new(super::Handle {
        stack: *prepared.stack,
        reference: prepared.reference,
        dt: prepared.timing.dt_control,
        theta: |_| None,
    })
}

/// The CARR's topics.
pub fn topics() -> Vec<Topic> {
    vec![
        Topic::new(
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
                ("payload_kg", "payload (the CARR carries none), kg"),
            ],
        ),
        Topic::new(
            "/carr/measurement",
            "softctl.CarrMeasurement",
            &[
                ("theta_x_rad", "encoder angle about x, rad"),
                ("theta_y_rad", "encoder angle about y, rad"),
            ],
        ),
        Topic::new(
            "/carr/reference",
            "softctl.CarrReference",
            &[
                ("theta_x_rad", "desired angle about x, rad"),
                ("theta_y_rad", "desired angle about y, rad"),
            ],
        ),
        Topic::new(
            "/carr/input",
            "softctl.RegulatorCommand",
            &[
                ("v1_v", "muscle 1 regulator command, V"),
                ("v2_v", "muscle 2 regulator command, V"),
                ("v3_v", "muscle 3 regulator command, V"),
                ("v4_v", "muscle 4 regulator command, V"),
            ],
        ),
        Topic::new(
            "/carr/controller",
            "softctl.CarrControllerStatus",
            CarrStatus::FIELDS,
        ),
    ]
}

/// Runs a prepared CARR scenario.
pub fn run(
    prepared: Prepared,
    file: &ScenarioFile,
    options: &RunOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<RunOutput, RunError> {
    let Prepared {
        mut plant,
        x0,
        mut stack,
        controller,
        reference,
        timing,
        noise,
        metrics_start,
        models,
    } = prepared;
    let topics = topics();
    let mut sensor = SensorNoise::new(Vector2::repeat(noise), file.scenario.seed);
    let inputs = crate::metrics::MetricsInputs {
        dt: timing.dt_control,
        start: metrics_start,
        goal_frequency: reference.frequency[0].max(reference.frequency[1]),
        true_inertia: f64::NAN,
    };
    let o_m = plant.params.geometry.o_m;
    let frames: crate::engine::FrameFn = Box::new(move |state: &[f64]| {
        // The footplate about its rotation centre O_m, R_y(θ_y) R_x(θ_x) (paper B Eq 1–4).
        let r = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::y_axis(), state[1])
            * nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::x_axis(), state[0]);
        vec![crate::engine::Frame {
            parent: "world",
            child: "footplate",
            translation: o_m.into(),
            rotation: crate::engine::quaternion(r.matrix()),
        }]
    });
    let geometry = plant.params.geometry;
    let mut first = true;
    let scene: crate::scene::SceneFn = Box::new(move |t: f64, state: &[f64]| {
        use crate::scene::{colors, cube, entity, line_list, pose, update, IDENTITY};
        // The four muscles from their fixed points to the plate's moving ones, each tick.
        let r = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::y_axis(), state[1])
            * nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::x_axis(), state[0]);
        let mut points = Vec::new();
        for i in 0..MUSCLES {
            points.push(geometry.ufp[i].into());
            points.push((geometry.o_m + r * geometry.mp[i]).into());
        }
        let mut entities = vec![entity(
            t,
            "world",
            "muscles",
            serde_json::json!({ "lines": [line_list(&points, 0.02, colors::MUSCLE)] }),
        )];
        if first {
            // The plate, 0.30 × 0.20 m (its assumed size), through its moving points.
            let depth = geometry.mp[0][2];
            entities.push(entity(
                t,
                "footplate",
                "footplate",
                serde_json::json!({ "cubes": [cube(pose([0.0, 0.0, depth], IDENTITY), [0.30, 0.20, 0.02], colors::PLATE)] }),
            ));
            first = false;
        }
        Some(update(t, entities, &[]))
    });
    let (memory, metrics, ticks, log) =
        sink_and_run(file, options, &inputs, Some((frames, scene)), &mut |sink| {
            engine::run(
                &mut plant,
                x0,
                timing,
                &mut sensor,
                stack.as_mut(),
                &reference,
                &[],
                &topics,
                sink,
                progress,
            )?;
            Ok(())
        })?;
    Ok(RunOutput {
        name: file.name().to_string(),
        robot: file.scenario.robot,
        controller,
        metrics: {
            let mut m = metrics;
            model_metrics(&mut m, &models);
            m
        },
        memory,
        log,
        theta: Vec::new(),
        dt_control: timing.dt_control,
        metrics_inputs: inputs,
        ticks,
    })
}

/// The models as metrics: `single_p1` … `lower_p3`, and where they were identified
/// `fit_single_rmse`, `fit_upper_rmse`, `fit_lower_rmse` (mean over the muscles each
/// was fitted to) and `fit_signal_rms`.
pub fn model_metrics(out: &mut Metrics, used: &ModelsUsed) {
    let m = &used.models;
    for (name, model) in [("single", m.single), ("upper", m.upper), ("lower", m.lower)] {
        for (k, p) in model.to_array().iter().enumerate() {
            out.push(format!("{name}_p{}", k + 1), *p);
        }
    }
    if let Some((rmse, signal)) = used.fit {
        out.push("fit_single_rmse", rmse[0]);
        out.push("fit_upper_rmse", rmse[1]);
        out.push("fit_lower_rmse", rmse[2]);
        out.push("fit_signal_rms", signal);
    }
}
