//! Paper A's Grub: the 1-DoF inflatable inverted pendulum with a tip mass, under PID,
//! nominal MPC or MRAC/MPC (the stacks of `softctl_adapt::stacks::grub`).
//!
//! Defaults (a key left out of the scenario): the truth carries paper A's 3 lb; the
//! controller's model has I = 0.1 kg·m² (paper A); MPC stacks run at 20 Hz and PID at
//! 100 Hz (assumed: the paper gives no rate; PID at 20 Hz with the 0.28 s pressure lag
//! goes unstable), the plant by RK4 at 1 kHz; IMU noise 0.1° and pressure noise
//! 0.05 psi (assumed); the run starts upright at rest with both chambers at
//! [`BASE_PRESSURE`]. The stacks' own defaults are documented where they are defined.
//!
//! Topics: `/grub/state` (`qd_rad_s`, `q_rad`, `p_plus_pa`, `p_minus_pa`,
//! `payload_kg`), `/grub/measurement`, `/grub/reference` (`q_goal_rad`),
//! `/grub/input`, `/grub/controller` ([`GrubStatus`]'s fields).

use super::{
    duration, events, finite, gain_matrix, joint_waveform, non_negative, omega_path, payload,
    positive, pressure_weights, rates, sink_and_run, theta0, theta_rows, unused, write_theta,
    Check, PressureWeights, RunError, RunOptions, RunOutput, Waveform,
};
use crate::engine::{self, Event, Timing, Topic};
use crate::scenario::{ControllerKind, FieldError, ScenarioFile};
use nalgebra::{Vector3, Vector4};
use softctl_adapt::mrac::MracSettings;
use softctl_adapt::pid::IsaGains;
use softctl_adapt::regressor::GRUB_PARAMS;
use softctl_adapt::stacks::grub::{
    model_with_inertia, GrubMpcSettings, GrubMpcStack, GrubPidSettings, GrubPidStack, GrubStatus,
    InertiaEstimateSettings, BASE_PRESSURE, CONTROL_HORIZON,
};
use softctl_adapt::Telemetry;
use softctl_plant::grub::{Grub, GrubParams, PAPER_PAYLOAD_KG};
use softctl_plant::noise::SensorNoise;
use softctl_plant::units::{deg_to_rad, PA_PER_PSI};

/// The Grub's controllers (the registry: one variant per controller type).
#[derive(Clone, Debug)]
enum Stack {
    Pid(Box<GrubPidStack>),
    Mpc(Box<GrubMpcStack>),
}

/// A Grub scenario, checked and built.
#[derive(Clone, Debug)]
pub struct Prepared {
    plant: Grub,
    stack: Stack,
    controller: &'static str,
    reference: Waveform<1>,
    timing: Timing,
    noise: Vector3<f64>,
    events: Vec<Event>,
    metrics_start: f64,
}

/// The controller's display name.
pub fn display_name(kind: ControllerKind) -> &'static str {
    match kind {
        ControllerKind::Pid => "PID",
        ControllerKind::MracMpc => "MRAC/MPC",
        ControllerKind::MracInput => "MRAC/MPC (Eq 12, on u)",
        _ => "Nominal MPC",
    }
}

/// The Grub truth's joint friction, N·m (assumed: ≈2 % of the chamber torque at the
/// 3 lb payload's holding pressure, as King Louie's [`super::king_louie`] joints).
const TRUTH_FRICTION_NM: f64 = 0.05;

fn truth(file: &ScenarioFile) -> Check<Grub> {
    let p = &file.scenario.plant;
    unused(
        p.regulator_tau_s.is_some(),
        "plant.regulator_tau_s",
        "by the Grub",
    )?;
    unused(
        p.linkage_stiffness_nm_per_rad.is_some(),
        "plant.linkage_stiffness_nm_per_rad",
        "by the Grub",
    )?;
    unused(
        p.damping_nms_per_rad.is_some(),
        "plant.damping_nms_per_rad",
        "by the Grub",
    )?;
    unused(
        p.footplate_inertia_kg_m2.is_some(),
        "plant.footplate_inertia_kg_m2",
        "by the Grub",
    )?;
    let mut params = GrubParams {
        payload: payload("plant", p.payload_kg, p.payload_lb)?.unwrap_or(PAPER_PAYLOAD_KG),
        ..GrubParams::default()
    };
    if let Some(k) = p.stiffness_nm_per_rad {
        params.joint.stiffness = non_negative("plant.stiffness_nm_per_rad", k)?;
    }
    super::hardware_errors(file, TRUTH_FRICTION_NM, &mut params.joint)?;
    if let Some(m) = p.link_mass_kg {
        let m = positive("plant.link_mass_kg", m)?;
        let l = params.tip_distance;
        params.link_mass = m;
        params.link_inertia = m * l * l / 3.0;
    }
    if let Some(l) = p.tip_distance_m {
        let l = positive("plant.tip_distance_m", l)?;
        if l > 2.0 {
            return Err(FieldError::new(
                "plant.tip_distance_m",
                "must be at most 2 m",
            ));
        }
        params.tip_distance = l;
        params.link_com = l / 2.0;
        params.link_inertia = params.link_mass * l * l / 3.0;
    }
    Ok(Grub::new(params))
}

/// The controller's model: its inertia given, or RLS-estimated by another scenario's
/// run (`model.inertia_from`), or its payload given.
fn model(file: &ScenarioFile, depth: usize) -> Result<Grub, RunError> {
    let m = &file.scenario.model;
    let Some(path) = &m.inertia_from else {
        return given_model(file).map_err(|e| RunError::from(file.locate(e)));
    };
    let key = "model.inertia_from";
    if m.inertia_kg_m2.is_some() || m.payload_kg.is_some() || m.payload_lb.is_some() {
        return Err(file
            .locate(FieldError::new(
                key,
                "give the model's inertia one way: inertia_kg_m2, inertia_from or a payload",
            ))
            .into());
    }
    let inertia = super::estimated_inertia(file, key, path, depth)?;
    Ok(model_with_inertia(inertia))
}

fn given_model(file: &ScenarioFile) -> Check<Grub> {
    let m = &file.scenario.model;
    let link = GrubParams::default().link_inertia;
    match (
        m.inertia_kg_m2,
        payload("model", m.payload_kg, m.payload_lb)?,
    ) {
        (Some(_), Some(_)) => Err(FieldError::new(
            "model.inertia_kg_m2",
            "give the model's inertia or its payload, not both",
        )),
        (Some(i), None) => {
            if !(i.is_finite() && i >= link && i <= 100.0) {
                return Err(FieldError::new(
                    "model.inertia_kg_m2",
                    format!("must be between the bare link's {link:.4} and 100 kg·m², got {i}"),
                ));
            }
            Ok(model_with_inertia(i))
        }
        (None, Some(kg)) => Ok(Grub::new(GrubParams {
            payload: kg,
            ..GrubParams::default()
        })),
        (None, None) => Ok(model_with_inertia(0.1)),
    }
}

fn inertia_estimate(file: &ScenarioFile, truth: &Grub) -> Check<Option<InertiaEstimateSettings>> {
    match &file.scenario.controller.rls {
        Some(r) => {
            let i0 = r.initial_inertia_kg_m2;
            if !(i0.is_finite() && (1e-4..=100.0).contains(&i0)) {
                return Err(FieldError::new(
                    "controller.rls.initial_inertia_kg_m2",
                    format!("must be a guess in 1e-4–100 kg·m² (the Grub's is 0.01–0.1), got {i0}"),
                ));
            }
            Ok(Some(InertiaEstimateSettings {
                model: *truth,
                initial: i0,
                sensor_dt: file.scenario.rates.sensor_dt_s,
            }))
        }
        None => Ok(None),
    }
}

fn velocity_tau(file: &ScenarioFile, default: f64) -> Check<f64> {
    match &file.scenario.controller.estimate {
        Some(e) => {
            unused(
                e.disturbance_gain.is_some(),
                "controller.estimate.disturbance_gain",
                "by the Grub",
            )?;
            non_negative(
                "controller.estimate.velocity_tau_s",
                e.velocity_tau_s.unwrap_or(default),
            )
        }
        None => Ok(default),
    }
}

fn mpc_settings(
    file: &ScenarioFile,
    dt: f64,
    truth: &Grub,
    depth: usize,
) -> Result<GrubMpcSettings, RunError> {
    let loc = |e: FieldError| RunError::from(file.locate(e));
    let c = &file.scenario.controller;
    let mut s = GrubMpcSettings {
        model: model(file, depth)?,
        dt,
        inertia_estimate: inertia_estimate(file, truth).map_err(loc)?,
        velocity_tau: velocity_tau(file, GrubMpcSettings::default().velocity_tau).map_err(loc)?,
        ..GrubMpcSettings::default()
    };
    if let Some(m) = &c.mpc {
        (|| -> Check<()> {
            if let Some(n) = m.horizon {
                if n != 20 {
                    return Err(FieldError::new(
                        "controller.mpc.horizon",
                        format!("the Grub's MPC is built for N = 20, got {n}"),
                    ));
                }
            }
            if let Some(n) = m.control_horizon {
                if !(1..=CONTROL_HORIZON).contains(&n) {
                    return Err(FieldError::new(
                        "controller.mpc.control_horizon",
                        format!("must be 1–{CONTROL_HORIZON}, got {n}"),
                    ));
                }
                s.control_horizon = n;
            }
            s.max_iter = super::max_iter(m, s.max_iter)?;
            unused(
                m.q_terminal.is_some(),
                "controller.mpc.q_terminal",
                "by the Grub's MPC",
            )?;
            unused(
                m.r.is_some(),
                "controller.mpc.r",
                "by the Grub (use r_per_psi2)",
            )?;
            unused(m.split.is_some(), "controller.mpc.split", "by the Grub")?;
            unused(
                m.recondense_tolerance.is_some(),
                "controller.mpc.recondense_tolerance",
                "by the Grub (its model is condensed once)",
            )?;
            pressure_weights(
                m,
                PressureWeights {
                    q: &mut s.q,
                    r: &mut s.r,
                    r_delta: &mut s.r_delta,
                    du_max: &mut s.du_max,
                },
            )?;
            if let Some(v) = m.soft_linear {
                s.soft_linear = non_negative("controller.mpc.soft_linear", v)?;
            }
            if let Some(v) = m.soft_quadratic {
                s.soft_quadratic = non_negative("controller.mpc.soft_quadratic", v)?;
            }
            Ok(())
        })()
        .map_err(loc)?;
    }
    if let Some(path) = omega_path(file).map_err(loc)? {
        let tau = adaptation_time(
            c.mrac.as_ref(),
            softctl_adapt::stacks::grub::ADAPTATION_TIME_S,
        )
        .map_err(loc)?;
        let mut mrac = GrubMpcSettings::designed_mrac(&s.model, dt, path, tau);
        if let Some(m) = &c.mrac {
            mrac_keys(&mut mrac, m).map_err(loc)?;
        }
        s.mrac = Some(mrac);
        s.theta0 = theta0::<GRUB_PARAMS, 1>(file, depth)?;
    }
    Ok(s)
}

/// τ_a of the designed MRAC gains: `controller.mrac.adaptation_time_s`, else
/// `default`; refused beside an explicit `gamma` (one way to give the gains).
pub(super) fn adaptation_time(
    m: Option<&crate::scenario::MracSection>,
    default: f64,
) -> Check<f64> {
    let Some(t) = m.and_then(|m| m.adaptation_time_s) else {
        return Ok(default);
    };
    if m.is_some_and(|m| m.gamma.is_some()) {
        return Err(FieldError::new(
            "controller.mrac.adaptation_time_s",
            "give the gains one way: gamma or adaptation_time_s",
        ));
    }
    positive("controller.mrac.adaptation_time_s", t)
}

/// Applies the scenario's MRAC keys to `mrac`.
pub(super) fn mrac_keys<const J: usize, const L: usize>(
    mrac: &mut MracSettings<J, L>,
    m: &crate::scenario::MracSection,
) -> Check<()> {
    if let Some(a) = m.alpha_per_s {
        // α = 0 would freeze the reference model at its start: q_ref never moves.
        mrac.alpha = nalgebra::SVector::repeat(positive("controller.mrac.alpha_per_s", a)?);
    }
    if let Some(g) = &m.gamma {
        mrac.gamma = gain_matrix("controller.mrac.gamma", g)?;
    }
    if let Some(g) = &m.sigma {
        mrac.sigma = gain_matrix("controller.mrac.sigma", g)?;
    }
    if let Some(d) = m.deadband_deg {
        mrac.deadband = deg_to_rad(non_negative("controller.mrac.deadband_deg", d)?);
    }
    if let Some(f) = m.follow_goal {
        mrac.follow_goal = f;
    }
    if m.regressor.is_some() && J != softctl_adapt::regressor::KING_LOUIE_PARAMS {
        return Err(FieldError::new(
            "controller.mrac.regressor",
            "only King Louie's Eq 14 has a choice of model",
        ));
    }
    mrac.validate()
        .map_err(|e| FieldError::new("controller.mrac", e.to_string()))
}

fn pid_settings(file: &ScenarioFile, dt: f64, truth: &Grub) -> Check<GrubPidSettings> {
    let c = &file.scenario.controller;
    unused(c.mpc.is_some(), "controller.mpc", "by PID")?;
    unused(c.mrac.is_some(), "controller.mrac", "by PID")?;
    let mut s = GrubPidSettings {
        dt,
        inertia_estimate: inertia_estimate(file, truth)?,
        ..GrubPidSettings::default()
    };
    if let Some(p) = &c.pid {
        unused(
            p.kc.is_some(),
            "controller.pid.kc",
            "by the Grub (use kc_psi_per_rad)",
        )?;
        unused(
            p.lambda_s.is_some(),
            "controller.pid.lambda_s",
            "by the Grub",
        )?;
        let g = s.gains;
        s.gains = IsaGains {
            kc: finite(
                "controller.pid.kc_psi_per_rad",
                p.kc_psi_per_rad.unwrap_or(g.kc / PA_PER_PSI),
            )? * PA_PER_PSI,
            ti: positive("controller.pid.ti_s", p.ti_s.unwrap_or(g.ti))?,
            td: non_negative("controller.pid.td_s", p.td_s.unwrap_or(g.td))?,
        };
    }
    Ok(s)
}

/// Checks the scenario and builds its plant, controller and reference.
pub fn prepare(file: &ScenarioFile, depth: usize) -> Result<Prepared, RunError> {
    let loc = |e: FieldError| RunError::from(file.locate(e));
    super::upper_limits(file).map_err(loc)?;
    let s = &file.scenario;
    let c = &s.controller;
    let plant = truth(file).map_err(loc)?;
    let default_dt = match c.kind {
        ControllerKind::Pid => 0.01,
        _ => 0.05,
    };
    let (dt, substeps) = rates(file, default_dt).map_err(loc)?;
    let sensor_substeps =
        super::sensor_substeps(file, dt, substeps, c.rls.is_some()).map_err(loc)?;
    let (reference, natural) = joint_waveform::<1>(file).map_err(loc)?;
    let (length, ticks) = duration(file, natural.unwrap_or(f64::INFINITY), dt).map_err(loc)?;
    let events = events(file, length).map_err(loc)?;
    (|| -> Check<()> {
        unused(c.ilc.is_some(), "controller.ilc", "by the Grub")?;
        unused(c.models.is_some(), "controller.models", "by the Grub")?;
        unused(
            s.noise.encoder_rad.is_some(),
            "noise.encoder_rad",
            "by the Grub",
        )?;
        Ok(())
    })()
    .map_err(loc)?;
    let angle = non_negative("noise.angle_deg", s.noise.angle_deg.unwrap_or(0.1)).map_err(loc)?;
    let pressure =
        non_negative("noise.pressure_psi", s.noise.pressure_psi.unwrap_or(0.05)).map_err(loc)?;
    let stack_error = |e: softctl_adapt::stacks::grub::StackError| {
        loc(FieldError::new("controller", e.to_string()))
    };
    let stack = match c.kind {
        ControllerKind::Pid => Stack::Pid(Box::new({
            unused(
                !s.model.is_empty(),
                "model",
                "by the Grub's PID (it has no model)",
            )
            .map_err(loc)?;
            GrubPidStack::new(&pid_settings(file, dt, &plant).map_err(loc)?).map_err(stack_error)?
        })),
        ControllerKind::Mpc | ControllerKind::MracMpc | ControllerKind::MracInput => {
            unused(c.pid.is_some(), "controller.pid", "by MPC").map_err(loc)?;
            Stack::Mpc(Box::new(
                GrubMpcStack::new(&mpc_settings(file, dt, &plant, depth)?).map_err(stack_error)?,
            ))
        }
        other => {
            return Err(loc(FieldError::new(
                "controller.kind",
                format!(
                    "`{}` is not a Grub controller (pid, mpc, mrac-mpc, mrac-input)",
                    other.name()
                ),
            )))
        }
    };
    let metrics_start = super::metrics_start(file, length).map_err(loc)?;
    Ok(Prepared {
        plant,
        stack,
        controller: display_name(c.kind),
        reference,
        timing: Timing {
            dt_control: dt,
            substeps,
            sensor_substeps,
            ticks,
        },
        noise: Vector3::new(
            deg_to_rad(angle),
            pressure * PA_PER_PSI,
            pressure * PA_PER_PSI,
        ),
        events,
        metrics_start,
    })
}

/// The prepared scenario's controller, for a loop the caller runs.
pub fn controller(prepared: Prepared) -> Box<dyn super::AnyController> {
    let dt = prepared.timing.dt_control;
    let reference = prepared.reference;
    match prepared.stack {
        Stack::Pid(stack) => Box::new(super::Handle {
            stack: *stack,
            reference,
            dt,
            theta: |_| None,
        }),
        Stack::Mpc(stack) => Box::new(super::Handle {
            stack: *stack,
            reference,
            dt,
            theta: |s: &GrubMpcStack| s.mrac().map(|m| theta_rows(m.theta())),
        }),
    }
}

/// The Grub's topics.
pub fn topics() -> Vec<Topic> {
    vec![
        Topic::new(
            "/grub/state",
            "softctl.GrubState",
            &[
                ("qd_rad_s", "joint velocity, rad/s"),
                ("q_rad", "joint angle, rad (0 = upright)"),
                ("p_plus_pa", "+ chamber pressure, Pa gauge"),
                ("p_minus_pa", "− chamber pressure, Pa gauge"),
                ("payload_kg", "tip payload of the truth, kg"),
            ],
        ),
        Topic::new(
            "/grub/measurement",
            "softctl.GrubMeasurement",
            &[
                ("q_rad", "measured angle, rad"),
                ("p_plus_pa", "measured + pressure, Pa gauge"),
                ("p_minus_pa", "measured − pressure, Pa gauge"),
            ],
        ),
        Topic::new(
            "/grub/reference",
            "softctl.GrubReference",
            &[("q_goal_rad", "goal angle, rad")],
        ),
        Topic::new(
            "/grub/input",
            "softctl.ChamberCommand",
            &[
                ("p_plus_des_pa", "commanded + pressure, Pa gauge"),
                ("p_minus_des_pa", "commanded − pressure, Pa gauge"),
            ],
        ),
        Topic::new(
            "/grub/controller",
            "softctl.GrubControllerStatus",
            GrubStatus::FIELDS,
        ),
    ]
}

/// Runs a prepared Grub scenario.
pub fn run(
    prepared: Prepared,
    file: &ScenarioFile,
    options: &RunOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<RunOutput, RunError> {
    let Prepared {
        mut plant,
        mut stack,
        controller,
        reference,
        timing,
        noise,
        events,
        metrics_start,
    } = prepared;
    let topics = topics();
    let true_inertia = plant.inertia();
    let x0 = Vector4::new(0.0, 0.0, BASE_PRESSURE, BASE_PRESSURE);
    let mut sensor = SensorNoise::new(noise, file.scenario.seed);
    let inputs = crate::metrics::MetricsInputs {
        dt: timing.dt_control,
        start: metrics_start,
        goal_frequency: match &reference {
            Waveform::Sine(s) => s.frequency[0],
            Waveform::Steps { .. } => 0.0,
        },
        true_inertia,
    };
    let tip = plant.params.tip_distance;
    let frames: crate::engine::FrameFn = Box::new(move |state: &[f64]| {
        // The link about the world's y axis, upright (+z) at q = 0; its tip at l.
        let q = state[1];
        let r = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::y_axis(), q);
        vec![
            crate::engine::Frame {
                parent: "world",
                child: "grub_link",
                translation: [0.0; 3],
                rotation: crate::engine::quaternion(r.matrix()),
            },
            crate::engine::Frame {
                parent: "grub_link",
                child: "grub_tip",
                translation: [0.0, 0.0, tip],
                rotation: [0.0, 0.0, 0.0, 1.0],
            },
        ]
    });
    use crate::scene::{colors, cylinder, pose, IDENTITY};
    let link = serde_json::json!({ "cylinders": [cylinder(
        pose([0.0, 0.0, tip / 2.0], IDENTITY), 0.08, tip, colors::LINK,
    )] });
    let scene =
        crate::scene::with_payload(vec![("grub_link".into(), "link".into(), link)], "grub_tip");
    let (memory, metrics, ticks, log) =
        sink_and_run(file, options, &inputs, Some((frames, scene)), &mut |sink| {
            match &mut stack {
                Stack::Pid(c) => engine::run(
                    &mut plant,
                    x0,
                    timing,
                    &mut sensor,
                    c.as_mut(),
                    &reference,
                    &events,
                    &topics,
                    sink,
                    progress,
                )?,
                Stack::Mpc(c) => engine::run(
                    &mut plant,
                    x0,
                    timing,
                    &mut sensor,
                    c.as_mut(),
                    &reference,
                    &events,
                    &topics,
                    sink,
                    progress,
                )?,
            };
            Ok(())
        })?;
    let theta = match &stack {
        Stack::Mpc(c) => c.mrac().map(|m| *m.theta()),
        Stack::Pid(_) => None,
    };
    if let Some(t) = &theta {
        write_theta(file, options, t)?;
    }
    Ok(RunOutput {
        name: file.name().to_string(),
        robot: file.scenario.robot,
        controller,
        memory,
        metrics,
        log,
        theta: theta.map(|t| theta_rows(&t)).unwrap_or_default(),
        dt_control: timing.dt_control,
        metrics_inputs: inputs,
        ticks,
    })
}
