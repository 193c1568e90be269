//! From a scenario to a run: each robot's module checks the scenario's keys, builds the
//! truth plant, the controller stack (from `softctl_adapt::stacks`), the reference and
//! the events, runs [`crate::engine::run`] and computes the papers' metrics from what
//! the sink saw.
//!
//! # The controller registry
//! Each robot module has one `match` from the scenario's `controller.kind` to a
//! controller type: adding a controller is one new type implementing
//! `softctl_adapt::Controller` plus one line there (and its name in
//! [`crate::scenario::ControllerKind`]).

pub mod carr;
pub mod grub;
pub mod king_louie;

use crate::engine::Memory;
use crate::log::LogError;
pub use crate::metrics::Metrics;
use crate::scenario::{FieldError, Gain, RobotKind, ScenarioError, ScenarioFile};
use std::borrow::Cow;
use std::path::PathBuf;

/// How a scenario runs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunOptions {
    /// Folder of the log (`<dir>/<name>.mcap`); `None`: the scenario's `log.path` or
    /// `runs/<name>.mcap`.
    pub out_dir: Option<PathBuf>,
    /// Write no log, whatever the scenario says.
    pub no_log: bool,
    /// Serve the log's channels live to the Foxglove app while the run goes.
    pub live: Option<crate::live::LiveOptions>,
    /// Keep every tick in [`RunOutput::memory`] (Python, plots and tests read it);
    /// `false`: only the metrics, computed while the run goes, so memory stays flat
    /// however long the run (the memory comes back empty).
    pub keep_ticks: bool,
}

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The scenario is wrong (exit code 2).
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The log could not be written (exit code 1).
    #[error(transparent)]
    Log(#[from] LogError),
    /// The run could not be carried out (exit code 1).
    #[error("{0}")]
    Runtime(String),
}

impl RunError {
    /// The process exit code for this error: 2 for a wrong scenario, 1 otherwise.
    pub fn exit_code(&self) -> u8 {
        match self {
            RunError::Scenario(_) => 2,
            _ => 1,
        }
    }
}

/// The result of a run.
#[derive(Clone, Debug)]
pub struct RunOutput {
    /// The scenario's name.
    pub name: String,
    /// The robot.
    pub robot: RobotKind,
    /// The controller's display name.
    pub controller: &'static str,
    /// Every tick.
    pub memory: Memory,
    /// The papers' metrics.
    pub metrics: Metrics,
    /// The log written, if any.
    pub log: Option<PathBuf>,
    /// MRAC's θ at the end, one row of parameters per link (empty without MRAC).
    pub theta: Vec<Vec<f64>>,
    /// Control sample time, s.
    pub dt_control: f64,
    /// What the metrics were computed with (as the log's metadata records it).
    pub metrics_inputs: crate::metrics::MetricsInputs,
    /// Ticks run (the memory's length when it was kept).
    pub ticks: usize,
}

/// Runs a scenario.
pub fn run(file: &ScenarioFile, options: &RunOptions) -> Result<RunOutput, RunError> {
    run_nested(file, options, 0)
}

/// Checks a scenario: every key, and that its plant, controller and reference build.
pub fn check(file: &ScenarioFile) -> Result<(), RunError> {
    match file.scenario.robot {
        RobotKind::Grub => grub::prepare(file, 0).map(|_| ()),
        RobotKind::KingLouie => king_louie::prepare(file, 0).map(|_| ()),
        RobotKind::Carr => carr::prepare(file).map(|_| ()),
    }
}

fn run_nested(
    file: &ScenarioFile,
    options: &RunOptions,
    depth: usize,
) -> Result<RunOutput, RunError> {
    let mut progress = |_f: f64| {};
    run_with_progress(file, options, depth, &mut progress)
}

/// Runs a scenario, reporting the fraction done to `progress`.
pub fn run_with_progress(
    file: &ScenarioFile,
    options: &RunOptions,
    depth: usize,
    progress: &mut dyn FnMut(f64),
) -> Result<RunOutput, RunError> {
    match file.scenario.robot {
        RobotKind::Grub => grub::run(grub::prepare(file, depth)?, file, options, progress),
        RobotKind::KingLouie => {
            king_louie::run(king_louie::prepare(file, depth)?, file, options, progress)
        }
        RobotKind::Carr => carr::run(carr::prepare(file)?, file, options, progress),
    }
}

/// Runs `scenarios` on `jobs` threads (at least one), results in the scenarios'
/// order. `progress(done, fraction)` hears how many runs are done and the fraction of
/// all ticks run, from any thread, often.
pub fn run_many(
    scenarios: &[ScenarioFile],
    options: &RunOptions,
    jobs: usize,
    progress: &(dyn Fn(usize, f64) + Sync),
) -> Vec<Result<RunOutput, RunError>> {
    run_fed(scenarios.len(), options, jobs, progress, &|_| {}, |send| {
        for (i, file) in scenarios.iter().enumerate() {
            send(i, Ok(Cow::Borrowed(file)));
        }
    })
}

/// [`run_many`] over `n` scenarios that `feed` hands to the workers as they are
/// ready (`send(i, file)`, each index once, in any order), so the workers start while
/// `feed` still prepares the rest; `send(i, Err(e))` records scenario `i` as failed
/// without running it. `finished(done)` hears each scenario's end (run or failed),
/// once, with the count of those ended so far. An index never sent is reported as a
/// run that did not finish.
pub fn run_fed<'s>(
    n: usize,
    options: &RunOptions,
    jobs: usize,
    progress: &(dyn Fn(usize, f64) + Sync),
    finished: &(dyn Fn(usize) + Sync),
    feed: impl FnOnce(&mut dyn FnMut(usize, Result<Cow<'s, ScenarioFile>, RunError>)),
) -> Vec<Result<RunOutput, RunError>> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::{mpsc, Mutex};
    let done = AtomicUsize::new(0);
    let fractions = Mutex::new(vec![0.0f64; n]);
    let results: Mutex<Vec<Option<Result<RunOutput, RunError>>>> =
        Mutex::new((0..n).map(|_| None).collect());
    let record = |i: usize, r: Result<RunOutput, RunError>| {
        if let Ok(mut all) = results.lock() {
            all[i] = Some(r);
        }
        finished(done.fetch_add(1, Ordering::Relaxed) + 1);
    };
    let (queue, work) = mpsc::channel::<(usize, Cow<'s, ScenarioFile>)>();
    let work = Mutex::new(work);
    // The next scenario (the lock is released before it runs).
    let next = || work.lock().ok().and_then(|w| w.recv().ok());
    std::thread::scope(|scope| {
        // Moved in here, so that a `feed` that panics closes the queue on its way out
        // and the workers end instead of waiting on it.
        let queue = queue;
        for _ in 0..jobs.clamp(1, n.max(1)) {
            scope.spawn(|| {
                while let Some((i, file)) = next() {
                    let mut report = |f: f64| {
                        let total = fractions.lock().map_or(0.0, |mut v| {
                            v[i] = f;
                            v.iter().sum::<f64>()
                        });
                        progress(done.load(Ordering::Relaxed), total / n as f64);
                    };
                    let r = run_with_progress(&file, options, 0, &mut report);
                    record(i, r);
                }
            });
        }
        feed(&mut |i, file| match file {
            Ok(file) => {
                // A closed queue means every worker is gone: the run is reported.
                if queue.send((i, file)).is_err() {
                    record(i, Err(RunError::Runtime("the run did not finish".into())));
                }
            }
            Err(e) => record(i, Err(e)),
        });
        drop(queue);
    });
    results
        .into_inner()
        .unwrap_or_default()
        .into_iter()
        .map(|r| r.unwrap_or_else(|| Err(RunError::Runtime("the run did not finish".into()))))
        .collect()
}

/// The log path of a run, or `None` when logging is off.
pub fn log_path_of(file: &ScenarioFile, options: &RunOptions) -> Option<PathBuf> {
    log_path(file, options)
}

fn log_path(file: &ScenarioFile, options: &RunOptions) -> Option<PathBuf> {
    if options.no_log || file.scenario.log.mcap == Some(false) {
        return None;
    }
    let name = format!("{}.mcap", file.name());
    Some(match (&options.out_dir, &file.scenario.log.path) {
        (Some(dir), _) => dir.join(name),
        (None, Some(p)) => p.clone(),
        (None, None) => PathBuf::from("runs").join(name),
    })
}

/// The topic of a run's 3D frames (`foxglove.FrameTransforms`, every link each tick).
pub const FRAMES_TOPIC: &str = "/tf";

/// Name of the metadata record every softctl log carries.
pub const METADATA: &str = "softctl";

/// The metadata record of a run's log: what made it, and the scenario in full, so that
/// `softctl review` recomputes the run's metrics from the log alone.
fn run_metadata(
    file: &ScenarioFile,
    inputs: &crate::metrics::MetricsInputs,
) -> std::collections::BTreeMap<String, String> {
    let s = &file.scenario;
    let mut m: std::collections::BTreeMap<String, String> = [
        ("library", format!("softctl {}", env!("CARGO_PKG_VERSION"))),
        ("name", file.name().to_string()),
        ("robot", s.robot.name().to_string()),
        ("controller", s.controller.kind.name().to_string()),
        ("seed", s.seed.to_string()),
        ("scenario", file.to_toml()),
        ("scenario_file", file.file_name()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    m.extend(inputs.to_metadata());
    m
}

/// Runs the loop into memory and, when `options` and the scenario want a log, into an
/// MCAP file written while the run goes, with the run's metadata, the scenario and (for
/// King Louie) the URDF attached, and served live when `options` say so. Returns the
/// memory and the log's path.
fn sink_and_run(
    file: &ScenarioFile,
    options: &RunOptions,
    inputs: &crate::metrics::MetricsInputs,
    frames: Option<(crate::engine::FrameFn, crate::scene::SceneFn)>,
    body: &mut dyn FnMut(&mut dyn crate::engine::Sink) -> Result<(), LogError>,
) -> Result<(Memory, Metrics, usize, Option<PathBuf>), RunError> {
    let mut memory = Memory::default();
    let mut metrics = crate::metrics::OnlineMetrics::new(file.scenario.robot, inputs);
    let log = log_path(file, options);
    if options.keep_ticks {
        let mut both = crate::engine::Tee(&mut metrics, &mut memory);
        run_into(file, options, inputs, frames, &log, &mut both, body)?;
    } else {
        run_into(file, options, inputs, frames, &log, &mut metrics, body)?;
    }
    Ok((memory, metrics.finish(), metrics.ticks(), log))
}

/// [`sink_and_run`]'s loop into `sink`, and into the log at `log` if any.
fn run_into(
    file: &ScenarioFile,
    options: &RunOptions,
    inputs: &crate::metrics::MetricsInputs,
    frames: Option<(crate::engine::FrameFn, crate::scene::SceneFn)>,
    log: &Option<PathBuf>,
    sink: &mut dyn crate::engine::Sink,
    body: &mut dyn FnMut(&mut dyn crate::engine::Sink) -> Result<(), LogError>,
) -> Result<(), RunError> {
    match log {
        Some(path) => {
            let mut mcap = crate::engine::McapSink::new(path)
                .with_metadata(METADATA, run_metadata(file, inputs))
                .with_attachment(
                    &format!("{}.toml", file.name()),
                    "application/toml",
                    file.to_toml().into_bytes(),
                );
            if let Some((frames, scene)) = frames {
                mcap = mcap.with_frames(FRAMES_TOPIC, frames).with_scene(scene);
            }
            if file.scenario.robot == RobotKind::KingLouie {
                let mut urdf = String::new();
                if softctl_plant::king_louie::KingLouie::default()
                    .write_urdf(&mut urdf)
                    .is_ok()
                {
                    mcap = mcap.with_attachment(
                        "king_louie.urdf",
                        "application/xml",
                        urdf.into_bytes(),
                    );
                }
            }
            if let Some(live_options) = &options.live {
                let live = crate::live::Live::start(live_options).map_err(RunError::Runtime)?;
                eprintln!(
                    "live: ws://{}:{} (Foxglove: Open connection…)",
                    live_options.host,
                    live.port()
                );
                mcap = mcap.with_tap(Box::new(live));
            }
            let mut tee = crate::engine::Tee(sink, &mut mcap);
            body(&mut tee)?;
        }
        None => body(sink)?,
    }
    Ok(())
}

// ---------------------------------------------------------------------------------
// Checks shared by the robots
// ---------------------------------------------------------------------------------

type Check<T> = Result<T, FieldError>;

fn finite(key: &str, v: f64) -> Check<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(FieldError::new(key, format!("must be finite, got {v}")))
    }
}

fn positive(key: &str, v: f64) -> Check<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(FieldError::new(
            key,
            format!("must be finite and > 0, got {v}"),
        ))
    }
}

/// `controller.mpc.max_iter`, if given: the solver's budget of working-set changes
/// per step (at least 1), or `default`.
fn max_iter(m: &crate::scenario::MpcSection, default: u32) -> Check<u32> {
    match m.max_iter {
        None => Ok(default),
        Some(0) => Err(FieldError::new(
            "controller.mpc.max_iter",
            "must be at least 1, got 0",
        )),
        Some(n) => Ok(n),
    }
}

fn non_negative(key: &str, v: f64) -> Check<f64> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(FieldError::new(
            key,
            format!("must be finite and ≥ 0, got {v}"),
        ))
    }
}

/// Upper limits of the scenario's numbers, one per key, checked in one place before a
/// robot is built (lower limits, types and what a robot uses are checked where each
/// key is read). Beyond them a value is not a setting but a typo, and it would end as
/// an overflow, a NaN metric or a runtime error deep in a run. `(key, limit, unit and
/// why)`; a key holding a list or a matrix limits every entry's magnitude.
pub const UPPER_LIMITS: &[(&str, f64, &str)] = &[
    ("duration_s", 1e6, "s (11.6 days)"),
    ("rates.control_dt_s", 10.0, "s"),
    ("rates.plant_dt_s", 1.0, "s"),
    (
        "plant.stiffness_nm_per_rad",
        1e3,
        "N·m/rad (80 times the arm's joints)",
    ),
    ("plant.link_mass_kg", 100.0, "kg"),
    ("plant.regulator_tau_s", 10.0, "s"),
    ("plant.linkage_stiffness_nm_per_rad", 1e5, "N·m/rad"),
    ("plant.damping_nms_per_rad", 1e4, "N·m·s/rad"),
    ("plant.footplate_inertia_kg_m2", 10.0, "kg·m²"),
    ("plant.friction_nm", 1e3, "N·m"),
    ("noise.angle_deg", 90.0, "deg (a sensor that says nothing)"),
    ("noise.pressure_psi", 20.0, "psi (the valves' whole range)"),
    ("noise.encoder_rad", 0.5, "rad"),
    ("controller.mpc.q", 1e12, "(a weight)"),
    ("controller.mpc.q_terminal", 1e12, "(a weight)"),
    ("controller.mpc.r", 1e12, "(a weight)"),
    ("controller.mpc.r_per_psi2", 1e12, "1/psi²"),
    ("controller.mpc.r_delta_per_psi2", 1e12, "1/psi²"),
    ("controller.mpc.du_max_psi", 1e3, "psi per tick"),
    ("controller.mpc.soft_linear", 1e12, "(a weight)"),
    ("controller.mpc.soft_quadratic", 1e12, "(a weight)"),
    (
        "controller.mpc.recondense_tolerance",
        1.0,
        "(a relative change of the model; 1 would hold it for ever)",
    ),
    ("controller.mrac.alpha_per_s", 1e3, "1/s"),
    ("controller.mrac.gamma", 1e6, "(an adaptation gain)"),
    ("controller.mrac.sigma", 1e6, "(a leakage gain)"),
    (
        "controller.mrac.deadband_deg",
        120.0,
        "deg (the joint range)",
    ),
    ("controller.mrac.theta0", 1e12, "(a parameter)"),
    ("controller.pid.kc_psi_per_rad", 1e6, "psi/rad"),
    ("controller.pid.kc", 1e6, "(a gain)"),
    ("controller.pid.ti_s", 1e6, "s"),
    ("controller.pid.td_s", 1e6, "s"),
    ("controller.pid.lambda_s", 1e6, "s"),
    ("controller.ilc.gain", 1e6, "(a learning gain)"),
    ("controller.rls.initial_inertia_kg_m2", 100.0, "kg·m²"),
    ("controller.estimate.velocity_tau_s", 10.0, "s"),
    (
        "controller.estimate.disturbance_gain",
        1.0,
        "(a gain of 0–1)",
    ),
    ("reference.hold_s", 1e6, "s"),
    ("reference.frequency_hz", 100.0, "Hz"),
    ("metrics.start_s", 1e6, "s"),
];

/// `metrics.start_s`, checked to fall inside a run of `length` seconds (a later start
/// would leave no tick to measure: every metric NaN).
fn metrics_start(file: &ScenarioFile, length: f64) -> Check<f64> {
    let Some(t) = file.scenario.metrics.start_s else {
        return Ok(0.0);
    };
    let t = non_negative("metrics.start_s", t)?;
    if t >= length {
        return Err(FieldError::new(
            "metrics.start_s",
            format!("must be before the end of the run ({length} s), got {t} s"),
        ));
    }
    Ok(t)
}

/// Checks every number of the scenario against [`UPPER_LIMITS`] (magnitudes).
pub(super) fn upper_limits(file: &ScenarioFile) -> Check<()> {
    let Ok(root) = toml::Value::try_from(&file.scenario) else {
        return Ok(());
    };
    fn numbers(v: &toml::Value, out: &mut Vec<f64>) {
        match v {
            toml::Value::Float(f) => out.push(*f),
            toml::Value::Integer(i) => out.push(*i as f64),
            toml::Value::Array(a) => a.iter().for_each(|x| numbers(x, out)),
            _ => {}
        }
    }
    for (key, limit, unit) in UPPER_LIMITS {
        let Some(v) = key.split('.').try_fold(&root, |t, part| t.get(part)) else {
            continue;
        };
        let mut values = Vec::new();
        numbers(v, &mut values);
        if let Some(bad) = values.iter().find(|x| x.abs() > *limit) {
            let limit = if *limit >= 1e4 {
                format!("{limit:e}")
            } else {
                format!("{limit}")
            };
            return Err(FieldError::new(
                *key,
                format!("must be at most {limit} {unit} in magnitude, got {bad:e}"),
            ));
        }
    }
    Ok(())
}

/// Heaviest payload any entry point accepts, kg (assumed: three times paper A's 3 lb
/// maximum; beyond it the inflatable links would not hold it).
pub const MAX_PAYLOAD_KG: f64 = 10.0;

/// A payload given in kg or lb (not both), in 0–[`MAX_PAYLOAD_KG`].
fn payload(prefix: &str, kg: Option<f64>, lb: Option<f64>) -> Check<Option<f64>> {
    let key = |k: &str| {
        if prefix.is_empty() {
            k.to_string()
        } else {
            format!("{prefix}.{k}")
        }
    };
    let (value, k) = match (kg, lb) {
        (Some(_), Some(_)) => {
            return Err(FieldError::new(
                key("payload_lb"),
                "give the payload in kg or in lb, not both",
            ))
        }
        (Some(m), None) => (m, key("payload_kg")),
        (None, Some(m)) => (m * softctl_plant::units::KG_PER_LB, key("payload_lb")),
        (None, None) => return Ok(None),
    };
    if !(value.is_finite() && (0.0..=MAX_PAYLOAD_KG).contains(&value)) {
        return Err(FieldError::new(
            k,
            format!("must be a mass in 0–{MAX_PAYLOAD_KG} kg (0–22 lb), got {value} kg"),
        ));
    }
    Ok(Some(value))
}

/// The controller and plant rates: `(dt_control, substeps)`.
fn rates(file: &ScenarioFile, default_control: f64) -> Check<(f64, usize)> {
    let r = &file.scenario.rates;
    let dt = positive(
        "rates.control_dt_s",
        r.control_dt_s.unwrap_or(default_control),
    )?;
    let plant = positive("rates.plant_dt_s", r.plant_dt_s.unwrap_or(1e-3))?;
    let n = (dt / plant).round();
    if n < 1.0 || (n * plant - dt).abs() > 1e-9 * dt {
        return Err(FieldError::new(
            "rates.plant_dt_s",
            format!("must divide the control sample time {dt} s into whole steps"),
        ));
    }
    if n > 1e6 {
        return Err(FieldError::new(
            "rates.plant_dt_s",
            "more than 10⁶ plant steps per tick",
        ));
    }
    Ok((dt, n as usize))
}

/// Plant steps per sensor sample (`rates.sensor_dt_s`, default the control sample
/// time `dt`, which `substeps` plant steps make); `reads` says whether the controller
/// reads samples between ticks (else the key is refused as ignored).
fn sensor_substeps(file: &ScenarioFile, dt: f64, substeps: usize, reads: bool) -> Check<usize> {
    let Some(sensor) = file.scenario.rates.sensor_dt_s else {
        return Ok(substeps);
    };
    unused(
        !reads,
        "rates.sensor_dt_s",
        "by this controller (only the Grub's RLS estimate reads samples between ticks)",
    )?;
    let sensor = positive("rates.sensor_dt_s", sensor)?;
    let plant = dt / substeps as f64;
    let every = (sensor / plant).round();
    let per_tick = substeps as f64 / every.max(1.0);
    if every < 1.0
        || (every * plant - sensor).abs() > 1e-9 * sensor
        || (per_tick.round() - per_tick).abs() > 1e-9
    {
        return Err(FieldError::new(
            "rates.sensor_dt_s",
            format!(
                "must be a whole number of plant steps ({plant} s) dividing the control sample time {dt} s"
            ),
        ));
    }
    Ok(every as usize)
}

/// What the truth's joints have and the controller's model lacks (Grub and King
/// Louie; `plant.stiffness_scale`, `plant.torque_gain_scale`, `plant.friction_nm`).
/// Defaults (assumed, of the size identification leaves and fabric joints have; paper A
/// notes that a re-inflated arm "settles in slightly different positions", so its
/// constants drift between identifications): stiffness 10 % above the model's,
/// chamber torque constants 10 % below, and Coulomb friction `friction` N·m.
fn hardware_errors(
    file: &ScenarioFile,
    friction: f64,
    joint: &mut softctl_plant::joint::AntagonisticJoint,
) -> Check<()> {
    let p = &file.scenario.plant;
    let scale = |key: &str, v: Option<f64>, default: f64| -> Check<f64> {
        let v = v.unwrap_or(default);
        if !(v.is_finite() && (0.5..=2.0).contains(&v)) {
            return Err(FieldError::new(key, format!("must be in 0.5–2, got {v}")));
        }
        Ok(v)
    };
    joint.stiffness *= scale("plant.stiffness_scale", p.stiffness_scale, 1.1)?;
    let gain = scale("plant.torque_gain_scale", p.torque_gain_scale, 0.9)?;
    joint.torque_per_psi_plus *= gain;
    joint.torque_per_psi_minus *= gain;
    joint.friction = non_negative("plant.friction_nm", p.friction_nm.unwrap_or(friction))?;
    Ok(())
}

/// The run's length and number of ticks from the reference's length `natural` (s).
fn duration(file: &ScenarioFile, natural: f64, dt: f64) -> Check<(f64, usize)> {
    let d = match file.scenario.duration_s {
        Some(d) => positive("duration_s", d)?,
        None => natural,
    };
    if d < dt {
        return Err(FieldError::new(
            if file.scenario.duration_s.is_some() {
                "duration_s"
            } else {
                "reference"
            },
            format!("the run ({d} s) is shorter than one control tick ({dt} s)"),
        ));
    }
    if d / dt > 1e8 {
        return Err(FieldError::new("duration_s", "more than 10⁸ control ticks"));
    }
    Ok((d, (d / dt).round() as usize))
}

/// The scenario's payload events, checked against the run's length.
fn events(file: &ScenarioFile, duration: f64) -> Check<Vec<crate::engine::Event>> {
    let mut last = f64::NEG_INFINITY;
    let mut out = Vec::new();
    for (i, e) in file.scenario.events.iter().enumerate() {
        let key = format!("events[{i}]");
        let t = non_negative(&format!("{key}.t_s"), e.t_s)?;
        if t < last {
            return Err(FieldError::new(
                format!("{key}.t_s"),
                "events must be in time order",
            ));
        }
        if t >= duration {
            return Err(FieldError::new(
                format!("{key}.t_s"),
                format!("{t} s is after the end of the run ({duration} s)"),
            ));
        }
        last = t;
        let m = payload(&key, e.payload_kg, e.payload_lb)?
            .ok_or_else(|| FieldError::new(format!("{key}.payload_kg"), "missing"))?;
        out.push(crate::engine::Event {
            t,
            payload_kg: m,
            known: e.known,
        });
    }
    Ok(out)
}

/// A gain matrix `J × L` from a scenario's [`Gain`].
fn gain_matrix<const J: usize, const L: usize>(
    key: &str,
    gain: &Gain,
) -> Check<nalgebra::SMatrix<f64, J, L>> {
    let m: nalgebra::SMatrix<f64, J, L> = match gain {
        Gain::All(v) => nalgebra::SMatrix::repeat(*v),
        Gain::PerParameter(v) if v.len() == J => {
            nalgebra::SMatrix::from_fn(|j, _| v[j])
        }
        Gain::PerLink(rows) if rows.len() == L && rows.iter().all(|r| r.len() == J) => {
            nalgebra::SMatrix::from_fn(|j, l| rows[l][j])
        }
        _ => {
            return Err(FieldError::new(
                key,
                format!("must be a number, a list of {J} (one per parameter) or {L} lists of {J} (one per link)"),
            ))
        }
    };
    if m.iter().all(|v| v.is_finite() && *v >= 0.0) {
        Ok(m)
    } else {
        Err(FieldError::new(key, "must be finite and ≥ 0"))
    }
}

/// MRAC's θ₀ from the scenario (inline, a θ file or another scenario's final θ).
fn theta0<const J: usize, const L: usize>(
    file: &ScenarioFile,
    depth: usize,
) -> Result<nalgebra::SMatrix<f64, J, L>, RunError> {
    let Some(m) = &file.scenario.controller.mrac else {
        return Ok(nalgebra::SMatrix::zeros());
    };
    let given = [
        m.theta0.is_some(),
        m.theta0_file.is_some(),
        m.theta0_from.is_some(),
    ];
    if given.iter().filter(|g| **g).count() > 1 {
        return Err(file
            .locate(FieldError::new(
                "controller.mrac.theta0",
                "give θ₀ one way: theta0, theta0_file or theta0_from",
            ))
            .into());
    }
    let from_rows = |key: &str, rows: &[Vec<f64>]| -> Check<nalgebra::SMatrix<f64, J, L>> {
        if rows.len() != L || rows.iter().any(|r| r.len() != J) {
            return Err(FieldError::new(
                key,
                format!("must be {L} rows (one per link) of {J} parameters"),
            ));
        }
        let t: nalgebra::SMatrix<f64, J, L> = nalgebra::SMatrix::from_fn(|j, l| rows[l][j]);
        if t.iter().all(|v| v.is_finite()) {
            Ok(t)
        } else {
            Err(FieldError::new(key, "must be finite"))
        }
    };
    if let Some(rows) = &m.theta0 {
        return from_rows("controller.mrac.theta0", rows).map_err(|e| file.locate(e).into());
    }
    if let Some(path) = &m.theta0_file {
        let path = file.resolve(path);
        return softctl_adapt::mrac::load_theta::<J, L>(&path).map_err(|e| {
            file.locate(FieldError::new(
                "controller.mrac.theta0_file",
                format!("{}: {e}", path.display()),
            ))
            .into()
        });
    }
    if let Some(path) = &m.theta0_from {
        let key = "controller.mrac.theta0_from";
        if depth >= 4 {
            return Err(file
                .locate(FieldError::new(key, "θ₀ scenarios nest more than 4 deep"))
                .into());
        }
        let path = file.resolve(path);
        let inner = ScenarioFile::load(&path, &[])
            .map_err(|e| file.locate(FieldError::new(key, format!("θ₀ scenario: {e}"))))?;
        // A θ₀ run is deterministic: run each scenario once per process.
        let cached = THETA_RUNS.lock().ok().and_then(|c| {
            c.iter()
                .find(|(s, _)| *s == inner.scenario)
                .map(|(_, t)| t.clone())
        });
        let theta = match cached {
            Some(t) => t,
            None => {
                let out = run_nested(
                    &inner,
                    &RunOptions {
                        no_log: true,
                        keep_ticks: false,
                        ..RunOptions::default()
                    },
                    depth + 1,
                )?;
                if let Ok(mut c) = THETA_RUNS.lock() {
                    c.push((inner.scenario.clone(), out.theta.clone()));
                }
                out.theta
            }
        };
        return from_rows(key, &theta).map_err(|e| {
            file.locate(FieldError::new(
                key,
                format!("{}: its θ does not fit: {}", path.display(), e.message),
            ))
            .into()
        });
    }
    Ok(nalgebra::SMatrix::zeros())
}

/// The final RLS inertia estimate of the scenario at `path` (relative to `file`), run
/// without a log: paper A Fig. 3's RLS-estimated model.
fn estimated_inertia(
    file: &ScenarioFile,
    key: &str,
    path: &std::path::Path,
    depth: usize,
) -> Result<f64, RunError> {
    let fail = |message: String| -> RunError { file.locate(FieldError::new(key, message)).into() };
    if depth >= 4 {
        return Err(fail("scenarios nest more than 4 deep".into()));
    }
    let path = file.resolve(path);
    let inner = ScenarioFile::load(&path, &[]).map_err(|e| fail(format!("{e}")))?;
    let out = run_nested(
        &inner,
        &RunOptions {
            no_log: true,
            keep_ticks: false,
            ..RunOptions::default()
        },
        depth + 1,
    )?;
    let link = softctl_plant::grub::GrubParams::default().link_inertia;
    match out.metrics.get("inertia_estimate_kg_m2") {
        Some(i) if i.is_finite() && i >= link && i <= 100.0 => Ok(i),
        Some(i) => Err(fail(format!(
            "{}: its estimate {i} kg·m² is outside the bare link's {link:.4}–100",
            path.display()
        ))),
        None => Err(fail(format!(
            "{}: its run has no RLS estimate (it needs [controller.rls])",
            path.display()
        ))),
    }
}

/// Final θ of the θ₀ scenarios run in this process.
static THETA_RUNS: std::sync::Mutex<Vec<(crate::Scenario, Vec<Vec<f64>>)>> =
    std::sync::Mutex::new(Vec::new());

/// `theta` as rows of parameters, one per link.
fn theta_rows<const J: usize, const L: usize>(
    theta: &nalgebra::SMatrix<f64, J, L>,
) -> Vec<Vec<f64>> {
    (0..L)
        .map(|l| theta.column(l).iter().copied().collect())
        .collect()
}

/// Writes `theta` where the scenario's `log.theta_out` says.
fn write_theta<const J: usize, const L: usize>(
    file: &ScenarioFile,
    options: &RunOptions,
    theta: &nalgebra::SMatrix<f64, J, L>,
) -> Result<(), RunError> {
    if options.no_log {
        return Ok(());
    }
    if let Some(p) = &file.scenario.log.theta_out {
        if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| RunError::Runtime(format!("{}: {e}", p.display())))?;
        }
        softctl_adapt::mrac::save_theta(p, theta)
            .map_err(|e| RunError::Runtime(format!("{}: {e}", p.display())))?;
    }
    Ok(())
}

/// The pressure-loop MPC keys the Grub and King Louie share, applied to their weights
/// (`q` per rad², `r`, `r_delta` per Pa², `du_max` Pa per tick).
struct PressureWeights<'a> {
    q: &'a mut f64,
    r: &'a mut f64,
    r_delta: &'a mut f64,
    du_max: &'a mut f64,
}

fn pressure_weights(m: &crate::scenario::MpcSection, w: PressureWeights<'_>) -> Check<()> {
    use softctl_plant::units::PA_PER_PSI;
    let psi2 = PA_PER_PSI * PA_PER_PSI;
    if let Some(q) = m.q {
        *w.q = non_negative("controller.mpc.q", q)?;
    }
    if let Some(r) = m.r_per_psi2 {
        *w.r = non_negative("controller.mpc.r_per_psi2", r)? / psi2;
    }
    if let Some(r) = m.r_delta_per_psi2 {
        *w.r_delta = non_negative("controller.mpc.r_delta_per_psi2", r)? / psi2;
    }
    if *w.r + *w.r_delta <= 0.0 {
        return Err(FieldError::new(
            "controller.mpc.r_per_psi2",
            "r_per_psi2 or r_delta_per_psi2 must be > 0",
        ));
    }
    if let Some(d) = m.du_max_psi {
        *w.du_max = positive("controller.mpc.du_max_psi", d)? * PA_PER_PSI;
    }
    Ok(())
}

/// Where an MRAC controller kind applies Ω (`None`: the kind has no MRAC, and a
/// `[controller.mrac]` table is an error).
fn omega_path(file: &ScenarioFile) -> Check<Option<softctl_adapt::mrac::OmegaPath>> {
    use crate::scenario::ControllerKind;
    use softctl_adapt::mrac::OmegaPath;
    let path = match file.scenario.controller.kind {
        ControllerKind::MracMpc => Some(OmegaPath::PredictionModel),
        ControllerKind::MracInput => Some(OmegaPath::Input),
        _ => None,
    };
    if path.is_none() && file.scenario.controller.mrac.is_some() {
        return Err(FieldError::new(
            "controller.mrac",
            "not used without MRAC (kind = \"mrac-mpc\" or \"mrac-input\")",
        ));
    }
    Ok(path)
}

/// Rejects a key of the scenario that this robot or controller does not use.
fn unused(present: bool, key: &str, why: &str) -> Check<()> {
    if present {
        Err(FieldError::new(key, format!("not used {why}")))
    } else {
        Ok(())
    }
}

/// A scenario's reference as a [`Reference`](softctl_adapt::Reference): steps or
/// sines (paper B's Table 3 experiments are sines too).
#[derive(Clone, Debug, PartialEq)]
pub enum Waveform<const NR: usize> {
    /// Piecewise-constant goals, rad.
    Steps {
        /// Goal rows.
        goals: Vec<[f64; NR]>,
        /// Time each row is held, s.
        hold: f64,
    },
    /// A sine per channel, rad.
    Sine(softctl_adapt::reference::Sine<NR>),
}

impl<const NR: usize> softctl_adapt::Reference<NR> for Waveform<NR> {
    fn at(&self, t: f64) -> nalgebra::SVector<f64, NR> {
        match self {
            Waveform::Steps { goals, hold } => {
                softctl_adapt::reference::Steps { goals, hold: *hold }.at(t)
            }
            Waveform::Sine(s) => s.at(t),
        }
    }
}

/// Largest goal or amplitude of a joint, deg (the joints' ±120° range).
const JOINT_RANGE_DEG: f64 = 120.0;

/// Steps or a sine of `NR` joint angles from the scenario's `reference` (in degrees
/// there), with the reference's own length (`None` for a sine).
fn joint_waveform<const NR: usize>(file: &ScenarioFile) -> Check<(Waveform<NR>, Option<f64>)> {
    use crate::scenario::{GoalRow, ReferenceKind};
    let r = &file.scenario.reference;
    let deg = softctl_plant::units::deg_to_rad;
    let in_range = |v: f64| v.is_finite() && v.abs() < JOINT_RANGE_DEG;
    match r.kind {
        ReferenceKind::Steps => {
            unused(
                r.amplitude_deg.is_some(),
                "reference.amplitude_deg",
                "by steps",
            )?;
            unused(
                r.frequency_hz.is_some(),
                "reference.frequency_hz",
                "by steps",
            )?;
            unused(r.experiment.is_some(), "reference.experiment", "by steps")?;
            let rows = r.goals_deg.as_ref().ok_or_else(|| {
                FieldError::new("reference.goals_deg", "missing: steps need goals")
            })?;
            if rows.is_empty() {
                return Err(FieldError::new(
                    "reference.goals_deg",
                    "must hold at least one step",
                ));
            }
            let mut goals = Vec::with_capacity(rows.len());
            for (i, row) in rows.iter().enumerate() {
                let values: Vec<f64> = match row {
                    GoalRow::One(v) => vec![*v],
                    GoalRow::Many(v) => v.clone(),
                };
                let key = format!("reference.goals_deg[{i}]");
                if values.len() != NR {
                    return Err(FieldError::new(
                        key,
                        format!(
                            "must hold {NR} angle(s), one per controlled joint, got {}",
                            values.len()
                        ),
                    ));
                }
                if !values.iter().all(|v| in_range(*v)) {
                    return Err(FieldError::new(
                        key,
                        "angles must be finite and within ±120°",
                    ));
                }
                goals.push(core::array::from_fn(|k| deg(values[k])));
            }
            let hold = positive(
                "reference.hold_s",
                r.hold_s.ok_or_else(|| {
                    FieldError::new("reference.hold_s", "missing: steps need a hold time")
                })?,
            )?;
            let natural = goals.len() as f64 * hold;
            Ok((Waveform::Steps { goals, hold }, Some(natural)))
        }
        ReferenceKind::Sine => {
            unused(r.goals_deg.is_some(), "reference.goals_deg", "by a sine")?;
            unused(r.hold_s.is_some(), "reference.hold_s", "by a sine")?;
            unused(r.experiment.is_some(), "reference.experiment", "by a sine")?;
            let a = r.amplitude_deg.as_ref().ok_or_else(|| {
                FieldError::new(
                    "reference.amplitude_deg",
                    "missing: a sine needs amplitudes",
                )
            })?;
            if a.len() != NR || !a.iter().all(|v| in_range(*v)) {
                return Err(FieldError::new(
                    "reference.amplitude_deg",
                    format!("must be {NR} finite amplitude(s) within ±120°"),
                ));
            }
            let f = positive(
                "reference.frequency_hz",
                r.frequency_hz.ok_or_else(|| {
                    FieldError::new(
                        "reference.frequency_hz",
                        "missing: a sine needs a frequency",
                    )
                })?,
            )?;
            if file.scenario.duration_s.is_none() {
                return Err(FieldError::new(
                    "duration_s",
                    "missing: a sine reference needs duration_s",
                ));
            }
            let sine =
                softctl_adapt::reference::Sine::new(core::array::from_fn(|k| deg(a[k])), [f; NR]);
            Ok((Waveform::Sine(sine), None))
        }
        ReferenceKind::Table3 => Err(FieldError::new(
            "reference.kind",
            "table3 is paper B's CARR experiments; this robot takes steps or sine",
        )),
    }
}

/// A scenario's controller alone, with its sizes and the names of its status fields:
/// for a loop someone else runs (the Python wheel, a ROS node driving a real robot).
/// Built by [`controller`]; each call steps the same `no_std` stack the runner steps.
pub trait AnyController: Send {
    /// Measurements, inputs and reference channels: `(NY, NU, NR)`.
    fn sizes(&self) -> (usize, usize, usize);
    /// The status fields `step` writes, `(name, description)`.
    fn fields(&self) -> &'static [(&'static str, &'static str)];
    /// The controller's sample time, s.
    fn dt(&self) -> f64;
    /// One tick: measurement `y` (NY values) at `t`, the reference held at `reference`
    /// (NR values) or, when `None`, the scenario's own reference; writes the input into
    /// `u` (NU) and the status into `status`. Returns whether the tick's solves were
    /// optimal.
    fn step(
        &mut self,
        t: f64,
        y: &[f64],
        reference: Option<&[f64]>,
        u: &mut [f64],
        status: &mut [f64],
    ) -> bool;
    /// Back to the state right after construction.
    fn reset(&mut self);
    /// MRAC's θ now, one row of parameters per link (`None` without MRAC).
    fn theta(&self) -> Option<Vec<Vec<f64>>>;
}

/// [`AnyController`] over a concrete stack.
struct Handle<C, W, const NY: usize, const NU: usize, const NR: usize> {
    stack: C,
    reference: W,
    dt: f64,
    theta: fn(&C) -> Option<Vec<Vec<f64>>>,
}

impl<C, W, const NY: usize, const NU: usize, const NR: usize> AnyController
    for Handle<C, W, NY, NU, NR>
where
    C: softctl_adapt::Controller<NY, NU, NR> + Send,
    W: softctl_adapt::Reference<NR> + Send,
{
    fn sizes(&self) -> (usize, usize, usize) {
        (NY, NU, NR)
    }
    fn fields(&self) -> &'static [(&'static str, &'static str)] {
        <C::Status as softctl_adapt::Telemetry>::FIELDS
    }
    fn dt(&self) -> f64 {
        self.dt
    }
    fn step(
        &mut self,
        t: f64,
        y: &[f64],
        reference: Option<&[f64]>,
        u: &mut [f64],
        status: &mut [f64],
    ) -> bool {
        use softctl_adapt::Telemetry;
        let y = nalgebra::SVector::<f64, NY>::from_fn(|i, _| y[i]);
        let (out, s) = match reference {
            Some(r) => {
                let held = nalgebra::SVector::<f64, NR>::from_fn(|i, _| r[i]);
                self.stack.step(t, &y, &held)
            }
            None => self.stack.step(t, &y, &self.reference),
        };
        u[..NU].copy_from_slice(out.as_slice());
        s.values(status);
        s.solved()
    }
    fn reset(&mut self) {
        self.stack.reset();
    }
    fn theta(&self) -> Option<Vec<Vec<f64>>> {
        (self.theta)(&self.stack)
    }
}

/// The controller of a scenario, built as a run builds it (its model, settings and
/// reference), to be stepped by the caller.
pub fn controller(file: &ScenarioFile) -> Result<Box<dyn AnyController>, RunError> {
    Ok(match file.scenario.robot {
        RobotKind::Grub => grub::controller(grub::prepare(file, 0)?),
        RobotKind::KingLouie => king_louie::controller(king_louie::prepare(file, 0)?),
        RobotKind::Carr => carr::controller(carr::prepare(file)?),
    })
}

/// A run recomputed from its log alone: the metrics of the ticks the log holds, by the
/// same functions the run used, and how much of the log could be read.
#[derive(Clone, Debug)]
pub struct Review {
    /// The run as its log tells it (`log` is the file reviewed).
    pub run: RunOutput,
    /// Messages read.
    pub messages: usize,
    /// What stopped the reading of a damaged log (`None`: read to its end).
    pub damage: Option<String>,
}

/// Reviews the log at `path` that a softctl run wrote.
pub fn review(path: &std::path::Path) -> Result<Review, RunError> {
    let not_ours = |why: String| {
        RunError::Scenario(ScenarioError::Invalid {
            file: path.display().to_string(),
            line: None,
            key: String::new(),
            message: why,
        })
    };
    let contents = crate::log::read_log(path).map_err(|e| match e {
        LogError::Io { .. } => RunError::Log(e),
        LogError::Mcap { .. } => not_ours(format!("not an MCAP log: {e}")),
        other => not_ours(other.to_string()),
    })?;
    let meta = contents
        .metadata
        .get(METADATA)
        .ok_or_else(|| not_ours("not a softctl log (no softctl metadata record)".into()))?;
    let text = meta
        .get("scenario")
        .ok_or_else(|| not_ours("its metadata holds no scenario".into()))?;
    let mut file = ScenarioFile::parse(text, &[]).map_err(RunError::Scenario)?;
    if let Some(n) = meta.get("name") {
        file.scenario.name = Some(n.clone());
    }
    let inputs = crate::metrics::MetricsInputs::from_metadata(meta)
        .ok_or_else(|| not_ours("its metadata lacks the metrics' inputs".into()))?;
    let robot = file.scenario.robot;
    let topics = match robot {
        RobotKind::Grub => grub::topics(),
        RobotKind::KingLouie => king_louie::topics(),
        RobotKind::Carr => carr::topics(),
    };
    let memory = Memory::from_log(topics, &contents);
    let memory_len = memory.len();
    let kind = file.scenario.controller.kind;
    let controller = match robot {
        RobotKind::Grub => grub::display_name(kind),
        RobotKind::KingLouie => king_louie::display_name(kind),
        RobotKind::Carr => carr::display_name(kind),
    };
    Ok(Review {
        run: RunOutput {
            name: file.name().to_string(),
            robot,
            controller,
            metrics: crate::metrics::of_run(robot, &memory, &inputs),
            memory,
            log: Some(path.to_path_buf()),
            theta: Vec::new(),
            dt_control: inputs.dt,
            metrics_inputs: inputs,
            ticks: memory_len,
        },
        messages: contents.messages,
        damage: contents.damage,
    })
}
