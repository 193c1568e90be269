//! Paper A's King Louie: the 4-DoF inflatable arm following step or sine goals on
//! links 2–4 under Coupling-Torque MPC (the stack of `softctl_adapt::stacks::king_louie`),
//! with a payload that can be attached and removed during the run.
//!
//! Defaults (a key left out of the scenario): no payload on the truth, none in the
//! controller's model; 100 Hz control, plant by RK4 at 1 kHz; motion-tracker noise
//! 0.1° and pressure noise 0.05 psi (assumed); the arm starts at rest at the first goal
//! with the chamber pressures that hold it there (link 1 at 0). `nominal` has the
//! offset-free estimate (L = 0.3), `paper-nominal` and the MRAC stacks have none (L = 0:
//! Ω is the paper's offset-free mechanism).
//!
//! Topics: `/king_louie/state` (`qd1_rad_s` … `p_minus4_pa`, `payload_kg`),
//! `/king_louie/measurement`, `/king_louie/reference` (`q_goal2_rad` … `q_goal4_rad`),
//! `/king_louie/input`, `/king_louie/controller` (`KingLouieStatus`'s fields).
//!
//! # Why this split, rate and horizon (assumed: measured on this model)
//! The truth arm's mechanical modes (16-state linearisation at `q = 0`) are a shoulder
//! pair at 5.5 rad/s, ζ = 0.29 with no payload and 3.1 rad/s, ζ = 0.16 with 3 lb
//! (the ≈2 s oscillation the old controller fell into), plus *overdamped* real modes
//! (−10, −11, −120, −1290 1/s; with 3 lb −10, −12, −59, −714): the distal links have
//! no resonance above the control band to resolve. The 44 and 98 rad/s "modes" of the
//! first version were those of `CouplingSplit::Blocks`' per-joint models, whose own
//! blocks are rows of `M⁻¹` (link 2: −M⁻¹₂₂ K_p ⇒ 16 rad/s where the arm has 5.5).
//! That split also puts `Σ_{j≠i} (M⁻¹)_ij (K_γ⁺ p⁺_j − K_γ⁻ p⁻_j − G_j …)` into the held
//! drift: terms of hundreds of rad/s² that cancel only when the model's gravity is
//! right, so with an unknown 3 lb (≈9 N·m at the shoulder) the held drift is wrong by
//! `M⁻¹`'s off-diagonals (≈50–300 kg⁻¹m⁻²) times newton-metres. `CouplingSplit::Torque`
//! removes the first problem (`M_ii` gives 6.2 rad/s for link 2) but keeps the second
//! through `M_ij q̈_j` with `q̈_j` from the wrong model. `CouplingSplit::QuasiStatic`
//! takes the other joints' accelerations as zero over the horizon (as the held drift
//! already takes their velocities as constant), so a payload error enters only as the
//! gravity torque it is. Measured (steps of the shipped steps (`scenarios/king_louie/steps_*.toml`), seed 1, q_goal error of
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
//! | paper-nominal, 100 Hz, quasi-static | 0.11 0.04 0.04 | 35 18 6.3 (settled sag) |
//! | nominal + estimate, 100 Hz, quasi-static | 0.15 0.06 0.06 | 0.58 0.24 0.11 |
//! | paper-nominal, 3 lb known to the model, quasi-static | | 9.3 4.5 1.4 (limit cycle ±71°) |
//! | paper-nominal, 3 lb known to the model, linearised | | 1.33 0.70 0.19 |
//! | **paper-nominal, 100 Hz, linearised** | 0.10 0.04 0.04 | 30 17 6.7 (settled sag) |
//! | **nominal + estimate, 100 Hz, linearised** | 0.15 0.06 0.06 | 0.39 0.08 0.08 |
//!
//! (All rows with a truth equal to the model, before the truth got its joint errors;
//! 100 Hz rows with Q = 50, R_Δ = 100 /psi²; at 20 Hz with the blocks split only
//! R_Δ ≥ 1000 /psi², 5–6 s rises, avoided the limit cycle, still 4–10° off with 3 lb.)
//! So the rate alone does not fix the payload; the split does (the quasi-static split
//! at 20 Hz, `N = 30` was not measured). The quasi-static split still holds each
//! joint's own gravity over the 1.5 s horizon; with a heavy payload that swings 35°
//! in it the prediction is wrong enough to limit-cycle even when the model knows the
//! payload, so the default is `CouplingSplit::Linearised`: the joint's own gravity
//! slope joins its stiffness (and MRAC's Ω is linearised the same way).
//! Paper-nominal with 3 lb is stable but sags by the unmodelled gravity torque over
//! the joint stiffness (≈9 N·m / 12.3 N·m/rad ≈ 40°): Eq 6 alone has no integral
//! action; the paper's hardware, 8.66°, had a model nearer its truth. MRAC/MPC with
//! the designed gains (`CtMpcSettings::designed_mrac`: Γ on the gravity entries only,
//! a 4 s adaptation time constant) from θ_{m=0} ends the 3 lb steps at 4.5 / 2.6 /
//! 0.9° on a truth equal to the model and 3.2 / 1.7 / 1.6° on the shipped truth with
//! its joint errors (with paper A's structure and one Γ = 3e-5 for every entry:
//! 28.6 / 19.6 / 3.4° and a limit cycle).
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

use super::grub::mrac_keys;
use super::{
    duration, events, joint_waveform, non_negative, omega_path, payload, pressure_weights, rates,
    sink_and_run, theta0, theta_rows, unused, write_theta, Check, PressureWeights, RunError,
    RunOptions, RunOutput, Waveform,
};
use crate::engine::{self, Event, Timing, Topic};
use crate::scenario::{ControllerKind, FieldError, ReferenceKind, ScenarioFile, Split};
use nalgebra::SVector;
use softctl_adapt::regressor::{KING_LOUIE_LINKS, KING_LOUIE_PARAMS};
use softctl_adapt::stacks::king_louie::{
    resting_state, CtMpcSettings, CtMpcStack, KingLouieStatus, RegressorForm, CONTROL_HORIZON,
    HORIZON, LINKS, NL,
};
use softctl_adapt::{Reference, Telemetry};
use softctl_plant::king_louie::{CouplingSplit, KingLouie, INPUTS, JOINTS, STATES};
use softctl_plant::noise::SensorNoise;
use softctl_plant::units::{deg_to_rad, PA_PER_PSI};

/// A King Louie scenario, checked and built.
#[derive(Clone, Debug)]
pub struct Prepared {
    plant: KingLouie,
    x0: SVector<f64, STATES>,
    u0: SVector<f64, INPUTS>,
    stack: Box<CtMpcStack>,
    mrac: bool,
    controller: &'static str,
    reference: Waveform<NL>,
    timing: Timing,
    noise: SVector<f64, 12>,
    events: Vec<Event>,
    metrics_start: f64,
}

/// The controller's display name.
pub fn display_name(kind: ControllerKind) -> &'static str {
    match kind {
        ControllerKind::PaperNominal => "Paper nominal (Eq 6)",
        ControllerKind::Nominal => "Nominal + offset-free estimate",
        ControllerKind::MracInput => "MRAC/MPC (Eq 12, on u)",
        _ => "MRAC/MPC",
    }
}

fn arm_payload(file: &ScenarioFile) -> Check<(f64, f64)> {
    let s = &file.scenario;
    let p = &s.plant;
    for (present, key) in [
        (
            p.stiffness_nm_per_rad.is_some(),
            "plant.stiffness_nm_per_rad",
        ),
        (p.link_mass_kg.is_some(), "plant.link_mass_kg"),
        (p.tip_distance_m.is_some(), "plant.tip_distance_m"),
        (p.regulator_tau_s.is_some(), "plant.regulator_tau_s"),
        (
            p.linkage_stiffness_nm_per_rad.is_some(),
            "plant.linkage_stiffness_nm_per_rad",
        ),
        (p.damping_nms_per_rad.is_some(), "plant.damping_nms_per_rad"),
        (
            p.footplate_inertia_kg_m2.is_some(),
            "plant.footplate_inertia_kg_m2",
        ),
        (s.model.inertia_kg_m2.is_some(), "model.inertia_kg_m2"),
        (s.model.inertia_from.is_some(), "model.inertia_from"),
        (s.noise.encoder_rad.is_some(), "noise.encoder_rad"),
        (s.controller.pid.is_some(), "controller.pid"),
        (s.controller.ilc.is_some(), "controller.ilc"),
        (s.controller.rls.is_some(), "controller.rls"),
        (s.controller.models.is_some(), "controller.models"),
    ] {
        unused(present, key, "by King Louie")?;
    }
    Ok((
        payload("plant", p.payload_kg, p.payload_lb)?.unwrap_or(0.0),
        payload("model", s.model.payload_kg, s.model.payload_lb)?.unwrap_or(0.0),
    ))
}

fn settings(
    file: &ScenarioFile,
    kind: ControllerKind,
    dt: f64,
    model_payload: f64,
    depth: usize,
) -> Result<CtMpcSettings, RunError> {
    let loc = |e: FieldError| RunError::from(file.locate(e));
    let c = &file.scenario.controller;
    let mut model = KingLouie::default();
    model.set_payload(model_payload);
    let mut s = CtMpcSettings {
        model,
        dt,
        disturbance_gain: if kind == ControllerKind::Nominal {
            0.3
        } else {
            0.0
        },
        ..CtMpcSettings::default()
    };
    (|| -> Check<()> {
        if let Some(m) = &c.mpc {
            if let Some(n) = m.horizon {
                if n != HORIZON {
                    return Err(FieldError::new(
                        "controller.mpc.horizon",
                        format!(
                            "King Louie's Coupling-Torque MPC is built for N = {HORIZON}, got {n}"
                        ),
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
            if let Some(t) = m.recondense_tolerance {
                s.recondense_tolerance = non_negative("controller.mpc.recondense_tolerance", t)?;
            }
            unused(
                m.r.is_some(),
                "controller.mpc.r",
                "by King Louie (use r_per_psi2)",
            )?;
            unused(
                m.soft_linear.is_some(),
                "controller.mpc.soft_linear",
                "by King Louie (no joint-limit rows)",
            )?;
            unused(
                m.soft_quadratic.is_some(),
                "controller.mpc.soft_quadratic",
                "by King Louie (no joint-limit rows)",
            )?;
            if let Some(q) = m.q_terminal {
                s.weights.q_terminal = non_negative("controller.mpc.q_terminal", q)?;
            }
            pressure_weights(
                m,
                PressureWeights {
                    q: &mut s.weights.q,
                    r: &mut s.weights.r,
                    r_delta: &mut s.weights.r_delta,
                    du_max: &mut s.du_max,
                },
            )?;
            if let Some(split) = m.split {
                s.split = match split {
                    Split::Blocks => CouplingSplit::Blocks,
                    Split::Torque => CouplingSplit::Torque,
                    Split::QuasiStatic => CouplingSplit::QuasiStatic,
                    Split::Linearised => CouplingSplit::Linearised,
                };
            }
        }
        if let Some(e) = &c.estimate {
            if let Some(t) = e.velocity_tau_s {
                s.velocity_tau = non_negative("controller.estimate.velocity_tau_s", t)?;
            }
            if let Some(l) = e.disturbance_gain {
                if !(l.is_finite() && (0.0..=1.0).contains(&l)) {
                    return Err(FieldError::new(
                        "controller.estimate.disturbance_gain",
                        format!("must be in 0–1, got {l}"),
                    ));
                }
                s.disturbance_gain = l;
            }
        }
        Ok(())
    })()
    .map_err(loc)?;
    if let Some(path) = omega_path(file).map_err(loc)? {
        let sine = file.scenario.reference.kind == ReferenceKind::Sine;
        let tau = super::grub::adaptation_time(
            c.mrac.as_ref(),
            softctl_adapt::stacks::king_louie::ADAPTATION_TIME_S,
        )
        .map_err(loc)?;
        let mut mrac = CtMpcSettings::designed_mrac(&s.model, dt, path, sine, tau);
        if let Some(m) = &c.mrac {
            mrac_keys(&mut mrac, m).map_err(loc)?;
            if let Some(r) = m.regressor {
                s.regressor = match r {
                    crate::scenario::RegressorChoice::Paper => RegressorForm::Paper,
                    crate::scenario::RegressorChoice::Split => RegressorForm::Split,
                    crate::scenario::RegressorChoice::Gravity => RegressorForm::Gravity,
                };
            }
        }
        s.mrac = Some(mrac);
        s.theta0 = theta0::<KING_LOUIE_PARAMS, KING_LOUIE_LINKS>(file, depth)?;
    }
    Ok(s)
}

/// King Louie's truth joint friction, N·m (assumed: ≈1 % of a joint's 27 N·m chamber
/// torque range; no public measurement).
const TRUTH_FRICTION_NM: f64 = 0.2;

/// The scenario's truth arm carrying `payload` kg: the public joints with the truth's
/// errors ([`super::hardware_errors`]).
fn truth(file: &ScenarioFile, payload: f64) -> Check<KingLouie> {
    let mut params = softctl_plant::king_louie::KingLouieParams::default();
    for joint in params.joints.iter_mut() {
        super::hardware_errors(file, TRUTH_FRICTION_NM, joint)?;
    }
    let mut arm = KingLouie::new(params);
    arm.set_payload(payload);
    Ok(arm)
}

/// Where the scenario's run starts: the truth's state at rest at the first goal and
/// the chamber commands that hold it there (what the controller starts from).
pub fn start(
    file: &ScenarioFile,
) -> Result<(SVector<f64, STATES>, SVector<f64, INPUTS>), RunError> {
    let prepared = prepare(file, 0)?;
    Ok((prepared.x0, prepared.u0))
}

/// Checks the scenario and builds its plant, controller and reference.
pub fn prepare(file: &ScenarioFile, depth: usize) -> Result<Prepared, RunError> {
    let loc = |e: FieldError| RunError::from(file.locate(e));
    super::upper_limits(file).map_err(loc)?;
    let s = &file.scenario;
    let kind = s.controller.kind;
    if !matches!(
        kind,
        ControllerKind::PaperNominal
            | ControllerKind::Nominal
            | ControllerKind::MracMpc
            | ControllerKind::MracInput
    ) {
        return Err(loc(FieldError::new(
            "controller.kind",
            format!(
                "`{}` is not a King Louie controller (paper-nominal, nominal, mrac-mpc, mrac-input)",
                kind.name()
            ),
        )));
    }
    let (truth_payload, model_payload) = arm_payload(file).map_err(loc)?;
    let (dt, substeps) = rates(file, 0.01).map_err(loc)?;
    let sensor_substeps = super::sensor_substeps(file, dt, substeps, false).map_err(loc)?;
    let (reference, natural) = joint_waveform::<NL>(file).map_err(loc)?;
    let (length, ticks) = duration(file, natural.unwrap_or(f64::INFINITY), dt).map_err(loc)?;
    let events = events(file, length).map_err(loc)?;
    let angle = non_negative("noise.angle_deg", s.noise.angle_deg.unwrap_or(0.1)).map_err(loc)?;
    let pressure =
        non_negative("noise.pressure_psi", s.noise.pressure_psi.unwrap_or(0.05)).map_err(loc)?;
    let plant = truth(file, truth_payload).map_err(loc)?;
    // At rest at the first goal, with the pressures that hold it there.
    let g0 = reference.at(0.0);
    let mut q0 = SVector::<f64, JOINTS>::zeros();
    for (l, &j) in LINKS.iter().enumerate() {
        q0[j] = g0[l];
    }
    let (x0, u0) = resting_state(&plant, &q0);
    let settings = settings(file, kind, dt, model_payload, depth)?;
    let stack = CtMpcStack::new(&settings, &x0, &u0)
        .map_err(|e| loc(FieldError::new("controller", e.to_string())))?;
    let metrics_start = super::metrics_start(file, length).map_err(loc)?;
    let rad = deg_to_rad(angle);
    let pa = pressure * PA_PER_PSI;
    Ok(Prepared {
        plant,
        x0,
        u0,
        stack: Box::new(stack),
        mrac: settings.mrac.is_some(),
        controller: display_name(kind),
        reference,
        timing: Timing {
            dt_control: dt,
            substeps,
            sensor_substeps,
            ticks,
        },
        noise: SVector::from_fn(|k, _| if k < JOINTS { rad } else { pa }),
        events,
        metrics_start,
    })
}

/// The prepared scenario's controller, for a loop the caller runs.
pub fn controller(prepared: Prepared) -> Box<dyn super::AnyController> {
    let mrac = prepared.mrac;
    Box::new(super::Handle {
        stack: *prepared.stack,
        reference: prepared.reference,
        dt: prepared.timing.dt_control,
        theta: if mrac {
            |s: &CtMpcStack| Some(theta_rows(&s.theta()))
        } else {
            |_| None
        },
    })
}

fn per_joint(
    prefix: &str,
    unit: &str,
    what: &str,
    joints: std::ops::RangeInclusive<usize>,
) -> Vec<(String, String)> {
    joints
        .map(|i| {
            (
                format!("{prefix}{i}_{unit}"),
                format!("{what} of joint {i}"),
            )
        })
        .collect()
}

/// King Louie's topics (fields numbered by joint, 1–4 as in the paper).
pub fn topics() -> Vec<Topic> {
    let mut state = [
        per_joint("qd", "rad_s", "velocity, rad/s,", 1..=4),
        per_joint("q", "rad", "angle, rad,", 1..=4),
        per_joint("p_plus", "pa", "+ chamber pressure, Pa gauge,", 1..=4),
        per_joint("p_minus", "pa", "− chamber pressure, Pa gauge,", 1..=4),
    ]
    .concat();
    let measurement = state[JOINTS..].to_vec();
    state.push(("payload_kg".into(), "payload of the truth, kg".into()));
    let topic = |name: &str, schema: &str, fields: Vec<(String, String)>| Topic {
        name: name.into(),
        schema: schema.into(),
        fields,
    };
    vec![
        topic("/king_louie/state", "softctl.KingLouieState", state),
        topic(
            "/king_louie/measurement",
            "softctl.KingLouieMeasurement",
            measurement,
        ),
        topic(
            "/king_louie/reference",
            "softctl.KingLouieReference",
            per_joint("q_goal", "rad", "goal angle, rad,", 2..=4),
        ),
        topic(
            "/king_louie/input",
            "softctl.KingLouieCommand",
            [
                per_joint("p_plus_des", "pa", "commanded + pressure, Pa gauge,", 1..=4),
                per_joint(
                    "p_minus_des",
                    "pa",
                    "commanded − pressure, Pa gauge,",
                    1..=4,
                ),
            ]
            .concat(),
        ),
        Topic::new(
            "/king_louie/controller",
            "softctl.KingLouieControllerStatus",
            KingLouieStatus::FIELDS,
        ),
    ]
}

/// Runs a prepared King Louie scenario.
pub fn run(
    prepared: Prepared,
    file: &ScenarioFile,
    options: &RunOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<RunOutput, RunError> {
    let Prepared {
        mut plant,
        x0,
        u0: _,
        mut stack,
        mrac,
        controller,
        reference,
        timing,
        noise,
        events,
        metrics_start,
    } = prepared;
    let topics = topics();
    let mut sensor = SensorNoise::new(noise, file.scenario.seed);
    let inputs = crate::metrics::MetricsInputs {
        dt: timing.dt_control,
        start: metrics_start,
        goal_frequency: match &reference {
            Waveform::Sine(s) => s.frequency[0],
            Waveform::Steps { .. } => 0.0,
        },
        true_inertia: f64::NAN,
    };
    let arm = KingLouie::default();
    // The tf tree of the URDF's joints, as ROS's robot_state_publisher gives it: each
    // link in its parent (link 1 in the world) at the joint's fixed origin, turned by
    // the joint's fixed rotation and then about its axis by q_i, and the gripper (where
    // a payload hangs) in link 4. A link's fixed part is one quaternion computed here.
    let chain = *arm.chain();
    let fixed: [nalgebra::UnitQuaternion<f64>; JOINTS] = core::array::from_fn(|i| {
        nalgebra::UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(
            chain.joints[i].rotation,
        ))
    });
    let gripper = arm.params().end_effector;
    let frames: crate::engine::FrameFn = Box::new(move |state: &[f64]| {
        const LINK: [&str; JOINTS] = ["link1", "link2", "link3", "link4"];
        let mut frames: Vec<crate::engine::Frame> = (0..JOINTS)
            .map(|i| {
                let joint = &chain.joints[i];
                let axis = nalgebra::Unit::new_unchecked(joint.axis);
                let r =
                    fixed[i] * nalgebra::UnitQuaternion::from_axis_angle(&axis, state[JOINTS + i]);
                crate::engine::Frame {
                    parent: if i == 0 { "world" } else { LINK[i - 1] },
                    child: LINK[i],
                    translation: joint.origin.into(),
                    rotation: [r.i, r.j, r.k, r.w],
                }
            })
            .collect();
        frames.push(crate::engine::Frame {
            parent: "link4",
            child: "gripper",
            translation: gripper.into(),
            rotation: [0.0, 0.0, 0.0, 1.0],
        });
        frames
    });
    use crate::scene::{colors, cylinder, pose, IDENTITY, Z_TO_X};
    use softctl_plant::king_louie::LINK_LENGTHS;
    // Link 1 a vertical cylinder, links 2–4 along their x axes (the inertias' shapes).
    let mut bodies = vec![(
        "link1".to_string(),
        "link1".to_string(),
        serde_json::json!({ "cylinders": [cylinder(pose([0.0, 0.0, 0.05], IDENTITY), 0.12, 0.10, colors::LINK)] }),
    )];
    for (k, (l, d)) in LINK_LENGTHS.iter().zip([0.12, 0.10, 0.08]).enumerate() {
        bodies.push((
            format!("link{}", k + 2),
            format!("link{}", k + 2),
            serde_json::json!({ "cylinders": [cylinder(pose([l / 2.0, 0.0, 0.0], Z_TO_X), d, *l, colors::LINK)] }),
        ));
    }
    let scene = crate::scene::with_payload(bodies, "gripper");
    let (memory, metrics, ticks, log) =
        sink_and_run(file, options, &inputs, Some((frames, scene)), &mut |sink| {
            engine::run(
                &mut plant,
                x0,
                timing,
                &mut sensor,
                stack.as_mut(),
                &reference,
                &events,
                &topics,
                sink,
                progress,
            )?;
            Ok(())
        })?;
    let theta = stack.theta();
    if mrac {
        write_theta(file, options, &theta)?;
    }
    Ok(RunOutput {
        name: file.name().to_string(),
        robot: file.scenario.robot,
        controller,
        metrics,
        memory,
        log,
        theta: if mrac { theta_rows(&theta) } else { Vec::new() },
        dt_control: timing.dt_control,
        metrics_inputs: inputs,
        ticks,
    })
}
