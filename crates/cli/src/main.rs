//! The `softctl` binary: a thin command-line layer over `softctl_cli`.
//!
//! Exit codes: 0 success, 2 a wrong scenario or argument (the message names the file,
//! the line and the key), 1 a failure while running (a log that cannot be written).

use clap::{Parser, Subcommand};
use softctl_cli::robots::{RunError, RunOptions, RunOutput};
use softctl_cli::scenario::{Override, RobotKind, ScenarioFile};
use softctl_cli::shipped;
use softctl_plant::units::rad_to_deg;
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Control of pneumatic soft robots: closed-loop scenarios of the Grub, King Louie and
/// the CARR ankle robot, logged to MCAP.
#[derive(Parser)]
#[command(name = "softctl", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Runs scenario files (several in parallel over the cores); with none, the
    /// built-in default (paper A's pick-and-place on King Louie under three
    /// controllers, side by side).
    Run {
        /// Scenario files, or names of shipped scenarios (`softctl scenarios`).
        files: Vec<PathBuf>,
        /// Folder for the logs (`DIR/<name>.mcap`).
        #[arg(short = 'o', long = "out-dir")]
        out_dir: Option<PathBuf>,
        /// The log of a single run.
        #[arg(long, conflicts_with = "out_dir")]
        out: Option<PathBuf>,
        /// Sets a scenario key: `--set controller.mrac.gamma=1e-3` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Seed of the sensor noise (the same as `--set seed=N`).
        #[arg(long)]
        seed: Option<u64>,
        /// Print each run's metrics and log path as one JSON object per line.
        #[arg(long)]
        json: bool,
        /// Write no log.
        #[arg(long)]
        no_log: bool,
        /// Parallel runs (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Serve the run's channels to the Foxglove app (Open connection, WebSocket)
        /// while it goes, paced to real time; the log is written as usual.
        #[arg(long)]
        live: bool,
        /// Port of the live view (`--live`; 0 picks a free one).
        #[arg(long, default_value_t = 8765, requires = "live")]
        port: u16,
        /// Simulated seconds per wall second in the live view (`--live`).
        #[arg(long, default_value_t = 1.0, requires = "live")]
        speed: f64,
    },
    /// Checks scenario files without running them.
    Check {
        /// Scenario files, or names of shipped scenarios.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Sets a scenario key (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Recomputes the papers' metrics of runs from their MCAP logs alone (a log cut
    /// short is read up to the damage).
    Review {
        /// Logs written by `softctl run`.
        #[arg(required = true)]
        logs: Vec<PathBuf>,
        /// Print each review as one JSON object per line.
        #[arg(long)]
        json: bool,
        /// Draw the logs, overlaid, into this PNG: per joint or axis the goal, the
        /// angle and the reference tracked, the inputs, and MRAC's Ω.
        #[arg(long, value_name = "OUT.png")]
        plot: Option<PathBuf>,
    },
    /// Runs a sweep: a base scenario over a grid or list of overrides (or several such
    /// sweeps as its parts), every point in parallel with a progress bar on a terminal;
    /// writes one row of metrics per point to `DIR/<sweep>.csv` and a summary plot to
    /// `DIR/<sweep>.png`.
    Sweep {
        /// The sweep file (see `sweeps/README.md`).
        file: PathBuf,
        /// Folder of the table and of the points' logs (default `runs`).
        #[arg(short = 'o', long = "out-dir")]
        out_dir: Option<PathBuf>,
        /// Parallel runs (default: the sweep's `jobs`, else the cores).
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// Reproduces the papers: runs every experiment of the parts named (default all:
    /// table1, fig3, table2, pickplace, identify, table4) in parallel, prints each
    /// simulated table beside the paper's values and the findings, and writes
    /// `DIR/report.md`, `DIR/report.json` and every run's log.
    Reproduce {
        /// Parts: table1, fig3, table2, pickplace, identify, table4 or all.
        parts: Vec<String>,
        /// Folder of the report and the logs (default `runs/reproduce`).
        #[arg(short = 'o', long = "out-dir")]
        out_dir: Option<PathBuf>,
        /// Print the report as JSON instead of markdown.
        #[arg(long)]
        json: bool,
        /// Write no logs (the report is still written).
        #[arg(long)]
        no_log: bool,
        /// Parallel runs (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// Lists the shipped scenarios, one line each.
    Scenarios,
    /// Prints the King Louie arm as URDF (for Foxglove, RViz and other tools).
    Urdf {
        /// Payload in the gripper, lb (0–3 in paper A).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        payload_lb: f64,
    },
}

/// `println!` that ends the process quietly when stdout is closed (`softctl scenarios |
/// head`): a closed pipe is the reader's choice, not an error to panic on.
macro_rules! say {
    ($($arg:tt)*) => {{
        let mut out = std::io::stdout().lock();
        if let Err(e) = writeln!(out, $($arg)*) {
            std::process::exit(if e.kind() == std::io::ErrorKind::BrokenPipe { 0 } else { 1 });
        }
    }};
}

/// An error and its exit code.
struct Failure(u8, String);

impl From<RunError> for Failure {
    fn from(e: RunError) -> Self {
        Failure(e.exit_code(), e.to_string())
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Ctrl-C: the runs stop at their next tick and close their logs; a second Ctrl-C
    // ends the process at once.
    let _ = ctrlc::set_handler(|| {
        if softctl_cli::engine::STOP.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
    });
    let command = cli.command.unwrap_or(Command::Run {
        files: Vec::new(),
        out_dir: None,
        out: None,
        set: Vec::new(),
        seed: None,
        json: false,
        no_log: false,
        jobs: None,
        live: false,
        port: 8765,
        speed: 1.0,
    });
    match real_main(command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure(code, message)) => {
            eprintln!("softctl: error: {message}");
            ExitCode::from(code)
        }
    }
}

fn overrides(set: &[String], seed: Option<u64>) -> Result<Vec<Override>, Failure> {
    let mut out: Vec<Override> = set
        .iter()
        .map(|s| s.parse().map_err(|e| Failure(2, format!("--set {e}"))))
        .collect::<Result<_, _>>()?;
    if let Some(seed) = seed {
        out.push(Override {
            key: "seed".into(),
            value: toml::Value::Integer(seed as i64),
        });
    }
    Ok(out)
}

fn load(files: &[PathBuf], sets: &[Override]) -> Result<Vec<ScenarioFile>, Failure> {
    if files.is_empty() {
        return shipped::DEFAULT
            .iter()
            .map(|d| ScenarioFile::load(d, sets).map_err(|e| Failure(2, e.to_string())))
            .collect();
    }
    files
        .iter()
        .map(|f| ScenarioFile::load(f, sets).map_err(|e| Failure(2, e.to_string())))
        .collect()
}

fn real_main(command: Command) -> Result<(), Failure> {
    match command {
        Command::Run {
            files,
            out_dir,
            out,
            set,
            seed,
            json,
            no_log,
            jobs,
            live,
            port,
            speed,
        } => {
            let default = files.is_empty();
            let sets = overrides(&set, seed)?;
            let mut scenarios = load(&files, &sets)?;
            if let Some(out) = out {
                if scenarios.len() > 1 {
                    return Err(Failure(
                        2,
                        "--out names one log; use -o DIR for several runs".into(),
                    ));
                }
                scenarios[0].scenario.log.path = Some(out);
            }
            // Check every scenario before running any, and that each log can be written.
            for s in &scenarios {
                softctl_cli::check(s)?;
            }
            if live && (scenarios.len() > 1 || no_log) {
                return Err(Failure(
                    2,
                    "--live serves one run's log as it is written: give one scenario, without --no-log"
                        .into(),
                ));
            }
            if live && !(speed.is_finite() && speed > 0.0) {
                return Err(Failure(2, format!("--speed must be > 0, got {speed}")));
            }
            let options = RunOptions {
                out_dir,
                no_log,
                live: live.then(|| softctl_cli::live::LiveOptions {
                    port,
                    speed,
                    ..Default::default()
                }),
                keep_ticks: false,
            };
            for s in &scenarios {
                if let Some(p) = softctl_cli::robots::log_path_of(s, &options) {
                    prepare_log(&p)?;
                }
            }
            let jobs = jobs
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
                .clamp(1, scenarios.len().max(1));
            let results = run_all(
                &scenarios,
                &options,
                jobs,
                !json && std::io::stderr().is_terminal(),
            );
            let mut first_error = None;
            // The default run's outputs, kept for the side-by-side table; any other
            // run's output (its whole memory) is dropped once printed.
            let mut defaults = Vec::new();
            for (s, r) in scenarios.iter().zip(results) {
                match r {
                    Ok(out) if json => say!("{}", json_line(&out)),
                    Ok(out) => {
                        print_run(&out);
                        if default {
                            defaults.push(out);
                        }
                    }
                    Err(e) => {
                        eprintln!("softctl: error: {}: {e}", s.name());
                        first_error.get_or_insert(Failure::from(e));
                    }
                }
            }
            if defaults.len() == shipped::DEFAULT.len() {
                print_side_by_side(&defaults);
            }
            if softctl_cli::engine::STOP.load(Ordering::SeqCst) {
                return Err(Failure(
                    130,
                    "stopped by Ctrl-C (the logs hold the run up to the stop)".into(),
                ));
            }
            match first_error {
                Some(Failure(code, _)) => Err(Failure(code, "some runs failed (see above)".into())),
                None => Ok(()),
            }
        }
        Command::Check { files, set } => {
            let sets = overrides(&set, None)?;
            for s in load(&files, &sets)? {
                softctl_cli::check(&s)?;
                say!(
                    "{}: ok ({}, {})",
                    s.file_name(),
                    s.scenario.robot.name(),
                    s.scenario.controller.kind.name()
                );
            }
            Ok(())
        }
        Command::Review { logs, json, plot } => {
            let mut first_error = None;
            let mut reviewed = Vec::new();
            for path in &logs {
                match softctl_cli::robots::review(path) {
                    Ok(r) => {
                        if json {
                            let mut v: serde_json::Value =
                                serde_json::from_str(&json_line(&r.run)).unwrap_or_default();
                            v["messages"] = r.messages.into();
                            v["damage"] = r.damage.clone().into();
                            say!("{v}");
                        } else {
                            print_run(&r.run);
                            match &r.damage {
                                None => say!("  read {} messages, to the end", r.messages),
                                Some(d) => say!(
                                    "  read {} messages; the log is damaged after them: {d}",
                                    r.messages
                                ),
                            }
                        }
                        reviewed.push(r.run);
                    }
                    Err(e) => {
                        eprintln!("softctl: error: {e}");
                        first_error.get_or_insert(Failure::from(e));
                    }
                }
            }
            if let (Some(out), false) = (&plot, reviewed.is_empty()) {
                let named: Vec<(&RunOutput, &str)> =
                    reviewed.iter().map(|r| (r, r.name.as_str())).collect();
                let figure =
                    softctl_cli::figures::runs_figure(&named).map_err(|e| Failure(2, e))?;
                prepare_log(out)?;
                figure.save(out).map_err(|e| Failure(1, e.to_string()))?;
                if !json {
                    say!("plot: {}", out.display());
                }
            }
            match first_error {
                Some(Failure(code, _)) => {
                    Err(Failure(code, "some logs could not be reviewed".into()))
                }
                None => Ok(()),
            }
        }
        Command::Reproduce {
            parts,
            out_dir,
            json,
            no_log,
            jobs,
        } => {
            let mut chosen = Vec::new();
            for p in if parts.is_empty() {
                vec!["all".to_string()]
            } else {
                parts
            } {
                chosen.extend(softctl_cli::reproduce::Part::parse(&p).map_err(|e| Failure(2, e))?);
            }
            let dir = out_dir.unwrap_or_else(|| PathBuf::from("runs/reproduce"));
            let report_path = dir.join("report.md");
            prepare_log(&report_path)?;
            let jobs =
                jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let start = Instant::now();
            let progress = |done: usize, total: usize| {
                if std::io::stderr().is_terminal() {
                    eprint!("\rreproduce: {done}/{total} runs");
                }
            };
            let r = softctl_cli::reproduce::reproduce(
                &chosen,
                (!no_log).then_some(dir.as_path()),
                jobs,
                &progress,
            )?;
            if std::io::stderr().is_terminal() {
                eprintln!();
            }
            let markdown = softctl_cli::reproduce::markdown(&r);
            let json_text = softctl_cli::reproduce::json(&r).to_string();
            let write = |path: &std::path::Path, text: &str| {
                std::fs::write(path, text)
                    .map_err(|e| Failure(1, format!("{}: {e}", path.display())))
            };
            write(&report_path, &markdown)?;
            for (name, figure) in &r.figures {
                figure
                    .save(dir.join(name))
                    .map_err(|e| Failure(1, e.to_string()))?;
            }
            write(&dir.join("report.json"), &json_text)?;
            if json {
                say!("{json_text}");
            } else {
                say!("{markdown}");
                say!(
                    "{} runs in {:.1} s; report: {}",
                    r.runs,
                    start.elapsed().as_secs_f64(),
                    report_path.display()
                );
            }
            Ok(())
        }
        Command::Sweep {
            file,
            out_dir,
            jobs,
        } => {
            let sweep =
                softctl_cli::sweep::Sweep::load(&file).map_err(|e| Failure(2, e.to_string()))?;
            let dir = out_dir.unwrap_or_else(|| PathBuf::from("runs"));
            let stem = file
                .file_stem()
                .map_or("sweep".into(), |s| s.to_string_lossy().into_owned());
            let table_path = dir.join(format!("{stem}.csv"));
            prepare_log(&table_path)?;
            let start = Instant::now();
            let bar = ProgressBar::new(std::io::stderr().is_terminal());
            let table = sweep
                .run_with_progress(Some(&dir), jobs, &|done, total| {
                    bar.show(done, total, done as f64 / total.max(1) as f64, "points")
                })
                .map_err(|e| Failure(2, e.to_string()))?;
            bar.finish(table.rows.len(), "points");
            std::fs::write(&table_path, table.csv())
                .map_err(|e| Failure(1, format!("{}: {e}", table_path.display())))?;
            let spec = sweep.file.plot.clone().unwrap_or_default();
            let plot_path = dir.join(format!("{stem}.png"));
            let plotted = match table.figure(&sweep.keys, &spec, &stem) {
                Some(figure) => {
                    figure
                        .save(&plot_path)
                        .map_err(|e| Failure(1, e.to_string()))?;
                    true
                }
                None => false,
            };
            let status = table
                .columns
                .iter()
                .position(|c| c == "status")
                .unwrap_or(0);
            let failed = table.rows.iter().filter(|r| r[status] != "ok").count();
            say!(
                "{}: {} points ({} failed) in {:.1} s; table: {}",
                file.display(),
                table.rows.len(),
                failed,
                start.elapsed().as_secs_f64(),
                table_path.display()
            );
            if plotted {
                say!("plot: {}", plot_path.display());
            }
            for r in table.rows.iter().filter(|r| r[status] != "ok").take(10) {
                say!("  point {}: {}", r[0], r[status]);
            }
            if failed > 10 {
                say!("  … and {} more (the table's status column)", failed - 10);
            }
            Ok(())
        }
        Command::Scenarios => {
            for (path, text) in shipped::SHIPPED {
                say!(
                    "{:<44} {}",
                    path.trim_end_matches(".toml"),
                    shipped::summary(text)
                );
            }
            Ok(())
        }
        Command::Urdf { payload_lb } => {
            let max_lb = softctl_cli::robots::MAX_PAYLOAD_KG / softctl_plant::units::KG_PER_LB;
            if !(payload_lb.is_finite() && (0.0..=max_lb).contains(&payload_lb)) {
                return Err(Failure(
                    2,
                    format!("--payload-lb must be a mass in 0–{max_lb:.0} lb, got {payload_lb}"),
                ));
            }
            let mut arm = softctl_plant::king_louie::KingLouie::default();
            arm.set_payload(payload_lb * softctl_plant::units::KG_PER_LB);
            let mut text = String::new();
            arm.write_urdf(&mut text)
                .map_err(|e| Failure(1, format!("URDF: {e}")))?;
            let mut out = std::io::stdout().lock();
            if let Err(e) = out.write_all(text.as_bytes()) {
                if e.kind() != std::io::ErrorKind::BrokenPipe {
                    return Err(Failure(1, format!("stdout: {e}")));
                }
            }
            Ok(())
        }
    }
}

/// Creates the log's folder and checks the file can be created, so that a path that
/// cannot be written fails at once instead of after the simulation. An existing file
/// is left as it is.
fn prepare_log(path: &std::path::Path) -> Result<(), Failure> {
    let fail = |e: std::io::Error| Failure(1, format!("{}: {e}", path.display()));
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(fail)?;
    }
    if path.is_dir() {
        return Err(Failure(1, format!("{}: is a folder", path.display())));
    }
    std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(path)
        .map_err(fail)?;
    Ok(())
}

/// One progress line on stderr for work longer than a second: `[###   ]  42.0 %
/// 3/7 runs done`, redrawn at most every 200 ms (off when not on a terminal).
struct ProgressBar {
    on: bool,
    start: Instant,
    last_print: Mutex<Instant>,
}

impl ProgressBar {
    fn new(on: bool) -> Self {
        ProgressBar {
            on,
            start: Instant::now(),
            last_print: Mutex::new(Instant::now()),
        }
    }

    /// `done` of `total` `what` finished, `fraction` of the work.
    fn show(&self, done: usize, total: usize, fraction: f64, what: &str) {
        self.print(done, total, fraction, what, false);
    }

    fn print(&self, done: usize, total: usize, fraction: f64, what: &str, force: bool) {
        if !self.on || self.start.elapsed() < Duration::from_secs(1) {
            return;
        }
        let Ok(mut last) = self.last_print.lock() else {
            return;
        };
        if !force && last.elapsed() < Duration::from_millis(200) {
            return;
        }
        *last = Instant::now();
        let pct = 100.0 * fraction;
        let bar_len = 30;
        let filled = (fraction * bar_len as f64).round().min(bar_len as f64) as usize;
        eprint!(
            "\r[{}{}] {pct:5.1} %  {done}/{total} {what} done ",
            "#".repeat(filled),
            " ".repeat(bar_len - filled),
        );
        let _ = std::io::stderr().flush();
    }

    /// The full bar and a newline, if a line was shown.
    fn finish(&self, total: usize, what: &str) {
        if self.on && self.start.elapsed() >= Duration::from_secs(1) {
            self.print(total, total, 1.0, what, true);
            eprintln!();
        }
    }
}

/// Runs every scenario on `jobs` threads (`softctl_cli::run_many`); on a terminal,
/// runs longer than a second show one progress line.
fn run_all(
    scenarios: &[ScenarioFile],
    options: &RunOptions,
    jobs: usize,
    show_progress: bool,
) -> Vec<Result<RunOutput, RunError>> {
    let n = scenarios.len();
    let bar = ProgressBar::new(show_progress);
    let results = softctl_cli::run_many(scenarios, options, jobs, &|done, f| {
        bar.show(done, n, f, "runs")
    });
    bar.finish(n, "runs");
    results
}

fn json_number(v: f64) -> serde_json::Value {
    serde_json::Number::from_f64(v).map_or(serde_json::Value::Null, serde_json::Value::Number)
}

fn json_line(out: &RunOutput) -> String {
    let metrics: serde_json::Map<String, serde_json::Value> = out
        .metrics
        .0
        .iter()
        .map(|(k, v)| (k.clone(), json_number(*v)))
        .collect();
    serde_json::json!({
        "name": out.name,
        "robot": out.robot.name(),
        "controller": out.controller,
        "ticks": out.ticks,
        "metrics": metrics,
        "log": out.log.as_ref().map(|p| p.display().to_string()),
    })
    .to_string()
}

fn deg(out: &RunOutput, key: &str) -> f64 {
    rad_to_deg(out.metrics.get(key).unwrap_or(f64::NAN))
}

/// The default run's controllers, metric by metric.
fn print_side_by_side(runs: &[RunOutput]) {
    say!();
    say!("Paper A's pick-and-place: 3 lb picked up at 90 s, put down at 210 s, unknown to the controllers");
    let mut head = format!("{:<30}", "");
    for o in runs {
        head.push_str(&format!(" {:>32}", o.controller));
    }
    say!("{head}");
    let row = |label: String, value: &dyn Fn(&RunOutput) -> f64| {
        let mut line = format!("{label:<30}");
        for o in runs {
            line.push_str(&format!(" {:>28.2} deg", value(o)));
        }
        say!("{line}");
    };
    for link in [2, 3, 4] {
        for (what, key) in [
            ("q_goal error", "goal_error_rad"),
            ("RMS error", "rms_error_rad"),
        ] {
            let key = format!("link{link}.{key}");
            row(format!("link {link} {what}"), &|o| deg(o, &key));
        }
    }
    row("mean q_goal error, links 2–4".into(), &|o| {
        [2, 3, 4]
            .iter()
            .map(|l| deg(o, &format!("link{l}.goal_error_rad")))
            .sum::<f64>()
            / 3.0
    });
}

fn print_run(out: &RunOutput) {
    let m = |k: &str| out.metrics.get(k).unwrap_or(f64::NAN);
    match out.robot {
        RobotKind::Grub => {
            say!("{}: Grub, {}", out.name, out.controller);
            say!(
                "  steps {}: RMS error {:.2} deg, q_goal error {:.2} deg, 95% rise time {:.2} s, solver failures {}",
                m("steps"),
                deg(out, "rms_error_rad"),
                deg(out, "goal_error_rad"),
                m("rise_time_s"),
                m("solver_failures")
            );
            if let Some(est) = out.metrics.get("inertia_estimate_kg_m2") {
                let settle = m("inertia_settling_s");
                let settle = if settle.is_finite() {
                    format!("{settle:.2} s after the first step")
                } else {
                    "never".to_string()
                };
                say!(
                    "  RLS inertia: {est:.4} kg·m² at the end (truth {:.4}); within ±5 % from {settle}",
                    m("inertia_truth_kg_m2")
                );
            }
        }
        RobotKind::KingLouie => {
            say!(
                "{}: King Louie, {}, links 2, 3, 4",
                out.name,
                out.controller
            );
            say!(
                "  RMS {:.2} {:.2} {:.2} deg, q_goal error {:.2} {:.2} {:.2} deg, 95% rise {:.2} {:.2} {:.2} s, solver failures {}",
                deg(out, "link2.rms_error_rad"),
                deg(out, "link3.rms_error_rad"),
                deg(out, "link4.rms_error_rad"),
                deg(out, "link2.goal_error_rad"),
                deg(out, "link3.goal_error_rad"),
                deg(out, "link4.goal_error_rad"),
                m("link2.rise_time_s"),
                m("link3.rise_time_s"),
                m("link4.rise_time_s"),
                m("joint_solver_failures")
            );
        }
        RobotKind::Carr => {
            let os = |v: f64| {
                if v.is_finite() {
                    format!("{v:.1}")
                } else {
                    "N/A".into()
                }
            };
            say!("{}: CARR, {}", out.name, out.controller);
            say!(
                "  RMSE {:.4} {:.4} rad, peak {:.4} {:.4} rad, overshoot {} {} %, solver failures {}",
                m("rmse_x_rad"),
                m("rmse_y_rad"),
                m("peak_x_rad"),
                m("peak_y_rad"),
                os(m("overshoot_x_pct")),
                os(m("overshoot_y_pct")),
                m("solver_failures")
            );
            let p = |n: &str| [1, 2, 3].map(|k| m(&format!("{n}_p{k}")));
            let (s, u, l) = (p("single"), p("upper"), p("lower"));
            say!(
                "  Eq 8 models [P1, P2, P3]: single {:.2} {:.2} {:.1}, upper {:.2} {:.2} {:.1}, lower {:.2} {:.2} {:.1}",
                s[0], s[1], s[2], u[0], u[1], u[2], l[0], l[1], l[2]
            );
            if let Some(fit) = out.metrics.get("fit_single_rmse") {
                say!(
                    "  fit RMSE single {fit:.3}, upper {:.3}, lower {:.3} (signal RMS {:.2})",
                    m("fit_upper_rmse"),
                    m("fit_lower_rmse"),
                    m("fit_signal_rms")
                );
            }
        }
    }
    if out.metrics.get("oscillating") == Some(1.0) {
        let worst = out
            .metrics
            .0
            .iter()
            .filter(|(k, _)| k.contains("oscillation"))
            .map(|(_, v)| *v)
            .fold(0.0, f64::max);
        say!(
            "  warning: sustained oscillation (a limit cycle of ±{:.1}°): the loop does not settle",
            rad_to_deg(worst)
        );
    }
    if let Some(p) = &out.log {
        say!(
            "  log: {} (open in Foxglove, or read with softctl.read_log in Python)",
            p.display()
        );
    }
}
