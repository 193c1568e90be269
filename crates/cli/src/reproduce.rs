//! `softctl reproduce`: every experiment of both papers' tables, run from the shipped
//! scenarios, each simulated figure beside the paper's hardware figure, and the
//! papers' findings checked one by one.
//!
//! Parts: `table1` (paper A Table I), `fig3` (paper A Fig. 3 and the RLS estimate of
//! Section III), `table2` (paper A Table II: King Louie steps with 0–3 lb and the sine
//! with 3 lb), `pickplace` (paper A's pick-and-place trial), `identify` (paper B Table
//! 2: PSO on the simulated CARR, and on noise-free Eq 8 data), `table4` (paper B Table
//! 4: the five Table 3 experiments under every controller). The paper's values are
//! transcribed here from the papers (`../shared/papers/REFERENCE.md` restates them).
//!
//! Nothing is tuned here: every row is a shipped scenario (or one with a seed set), so
//! `softctl run NAME` gives the same figures. Findings C1–C7 each state the paper's
//! claim, what the simulation shows, with numbers, and whether it reproduces.

use crate::engine::{REFERENCE, STATE};
use crate::figures::{error_panel, panel};
use crate::plot::Figure;
use crate::robots::{run_many, RunError, RunOptions, RunOutput};
use crate::scenario::{Override, ScenarioFile};
use softctl_adapt::identify::{identify_dual, identify_single, synthetic, IdentifySettings};
use softctl_adapt::pso::PsoSettings;
use softctl_plant::pam_linear::PamLinear;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One part of the reproduction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Part {
    /// Paper A Table I: the Grub with 3 lb, nominal MPC and MRAC/MPC.
    Table1,
    /// Paper A Fig. 3: the Grub's model inertia 0.01, 0.1, 1 kg·m² and RLS-estimated.
    Fig3,
    /// Paper A Table II: King Louie steps with 0–3 lb, the sine with 3 lb.
    Table2,
    /// Paper A's pick-and-place trial.
    PickPlace,
    /// Paper B Table 2: muscle identification by PSO.
    Identify,
    /// Paper B Table 4: the ankle robot's five experiments under every controller.
    Table4,
}

/// Every part, in the papers' order.
pub const ALL: [Part; 6] = [
    Part::Table1,
    Part::Fig3,
    Part::Table2,
    Part::PickPlace,
    Part::Identify,
    Part::Table4,
];

impl Part {
    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Part::Table1 => "table1",
            Part::Fig3 => "fig3",
            Part::Table2 => "table2",
            Part::PickPlace => "pickplace",
            Part::Identify => "identify",
            Part::Table4 => "table4",
        }
    }

    /// The parts a command-line word names (`all`: every part).
    pub fn parse(word: &str) -> Result<Vec<Part>, String> {
        if word == "all" {
            return Ok(ALL.to_vec());
        }
        ALL.iter()
            .find(|p| p.name() == word)
            .map(|p| vec![*p])
            .ok_or_else(|| {
                format!(
                    "`{word}` is not a part (table1, fig3, table2, pickplace, identify, table4, all)"
                )
            })
    }
}

/// A column of a table: a metric, its unit conversion and its printed digits.
#[derive(Clone, Debug)]
struct Column {
    title: String,
    metric: String,
    scale: f64,
    digits: usize,
}

fn column(title: &str, metric: &str, scale: f64, digits: usize) -> Column {
    Column {
        title: title.into(),
        metric: metric.into(),
        scale,
        digits,
    }
}

const DEG: f64 = 180.0 / std::f64::consts::PI;

/// A row to run: a label, the run's key (a shipped scenario, maybe with a seed) and
/// the paper's values in the columns' units.
#[derive(Clone, Debug)]
struct RowSpec {
    label: String,
    job: Job,
    paper: Vec<Option<f64>>,
    /// Leading columns that are defined for this run (a sine has no q_goal error or
    /// rise time); the others print as "—".
    defined: usize,
}

/// A run: a shipped scenario, maybe a seed and `key=value` overrides (TOML values),
/// named for its log.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Job {
    scenario: String,
    seed: Option<u64>,
    sets: Vec<(String, String)>,
}

impl Job {
    fn shipped(name: &str) -> Self {
        Job {
            scenario: name.into(),
            seed: None,
            sets: Vec::new(),
        }
    }

    fn seeded(name: &str, seed: u64) -> Self {
        Job {
            seed: Some(seed),
            ..Job::shipped(name)
        }
    }

    fn key(&self) -> String {
        let mut key = self.scenario.replace('/', "_");
        if let Some(s) = self.seed {
            key += &format!("_seed{s}");
        }
        for (k, v) in &self.sets {
            key += &format!(
                "_{}-{}",
                k.rsplit('.').next().unwrap_or(k),
                v.trim_matches('"')
            );
        }
        key
    }
}

/// The CARR run that reports paper B's swarm's identification.
fn paper_swarm_job() -> Job {
    Job {
        sets: vec![("controller.models.budget".into(), "\"paper\"".into())],
        ..Job::shipped("carr/x_axis_mpc_dual")
    }
}

/// A table of the report: simulated values beside the paper's.
#[derive(Clone, Debug, PartialEq)]
pub struct Section {
    /// The part it belongs to.
    pub part: Part,
    /// Heading.
    pub title: String,
    /// The command that reruns its rows.
    pub command: String,
    /// Column titles (units in them).
    pub columns: Vec<String>,
    /// Printed digits of each column.
    pub digits: Vec<usize>,
    /// Rows.
    pub rows: Vec<Row>,
    /// Remarks printed under the table.
    pub notes: Vec<String>,
}

/// One row: the simulated values and the paper's.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// What the row is.
    pub label: String,
    /// The shipped scenario it ran (empty for rows not run from a scenario).
    pub scenario: String,
    /// Simulated values (NaN: not defined for this run).
    pub ours: Vec<f64>,
    /// The paper's values (`None`: the paper gives none).
    pub paper: Vec<Option<f64>>,
    /// Whether the run was flagged as a sustained oscillation.
    pub oscillating: bool,
}

/// Whether a finding of a paper holds in simulation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// It holds.
    Reproduced,
    /// It holds in part (the detail says which part).
    Partly,
    /// It does not hold.
    NotReproduced,
}

impl Verdict {
    /// As printed.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Reproduced => "reproduced",
            Verdict::Partly => "partly reproduced",
            Verdict::NotReproduced => "not reproduced",
        }
    }
}

/// One of the papers' findings, checked.
#[derive(Clone, Debug, PartialEq)]
pub struct Finding {
    /// `C1` … `C7`.
    pub id: &'static str,
    /// The paper's claim.
    pub claim: &'static str,
    /// Whether it holds.
    pub verdict: Verdict,
    /// The numbers, and why.
    pub detail: String,
}

/// What `softctl reproduce` found.
#[derive(Clone, Debug, PartialEq)]
pub struct Reproduction {
    /// The tables.
    pub sections: Vec<Section>,
    /// The findings of the parts run.
    pub findings: Vec<Finding>,
    /// Closed-loop runs made.
    pub runs: usize,
    /// The logs written.
    pub logs: Vec<PathBuf>,
    /// Plots of the runs: file name (`paper_a.png`, `paper_b.png`) and figure.
    pub figures: Vec<(String, Figure)>,
}

fn grub_columns() -> Vec<Column> {
    vec![
        column("RMS error °", "rms_error_rad", DEG, 2),
        column("q_goal error °", "goal_error_rad", DEG, 2),
        column("95 % rise s", "rise_time_s", 1.0, 2),
    ]
}

fn arm_columns() -> Vec<Column> {
    let mut c = Vec::new();
    for (what, metric, scale) in [
        ("RMS °", "rms_error_rad", DEG),
        ("q_goal °", "goal_error_rad", DEG),
        ("rise s", "rise_time_s", 1.0),
    ] {
        for link in 2..=4 {
            c.push(column(
                &format!("{what} L{link}"),
                &format!("link{link}.{metric}"),
                scale,
                2,
            ));
        }
    }
    c
}

fn carr_columns() -> Vec<Column> {
    vec![
        column("RMSE x rad", "rmse_x_rad", 1.0, 4),
        column("RMSE y rad", "rmse_y_rad", 1.0, 4),
        column("peak x rad", "peak_x_rad", 1.0, 4),
        column("peak y rad", "peak_y_rad", 1.0, 4),
        column("OS x %", "overshoot_x_pct", 1.0, 1),
        column("OS y %", "overshoot_y_pct", 1.0, 1),
    ]
}

fn row(label: &str, scenario: &str, paper: &[Option<f64>]) -> RowSpec {
    RowSpec {
        label: label.into(),
        job: Job::shipped(scenario),
        paper: paper.to_vec(),
        defined: usize::MAX,
    }
}

/// A King Louie sine row: only the RMS errors are defined.
fn sine_row(label: &str, scenario: &str, paper: &[Option<f64>]) -> RowSpec {
    RowSpec {
        defined: 3,
        ..row(label, scenario, paper)
    }
}

fn some(v: &[f64]) -> Vec<Option<f64>> {
    v.iter().map(|x| Some(*x)).collect()
}

/// A table to run: its rows and columns.
struct Plan {
    part: Part,
    title: &'static str,
    columns: Vec<Column>,
    rows: Vec<RowSpec>,
    notes: Vec<String>,
}

/// Seeds of the RLS runs (C1).
const RLS_SEEDS: [u64; 5] = [1, 2, 3, 4, 5];

fn plans(part: Part) -> Vec<Plan> {
    match part {
        Part::Table1 => vec![Plan {
            part,
            title: "Paper A, Table I: the Grub with 3 lb",
            columns: grub_columns(),
            rows: vec![
                row(
                    "Nominal MPC (model I = 0.1 kg·m²)",
                    "grub/table1_nominal",
                    &some(&[17.22, 2.94, 6.29]),
                ),
                row(
                    "MRAC/MPC (Eq 7)",
                    "grub/table1_mrac_mpc",
                    &some(&[15.90, 2.10, 5.97]),
                ),
                row(
                    "Nominal MPC, model without the tip mass (I = 0.01 kg·m²)",
                    "grub/wrong_model_nominal",
                    &[],
                ),
                row(
                    "MRAC/MPC (Eq 7), model without the tip mass",
                    "grub/wrong_model_mrac_mpc",
                    &[],
                ),
            ],
            notes: vec![],
        }],
        Part::Fig3 => vec![
            Plan {
                part,
                title: "Paper A, Fig. 3: nominal MPC on the Grub (3 lb) with the model's inertia set",
                columns: grub_columns(),
                rows: vec![
                    row("model I = 0.01 kg·m²", "grub/wrong_model_nominal", &[]),
                    row("model I = 0.1 kg·m²", "grub/table1_nominal", &[]),
                    row("model I = 1 kg·m²", "grub/fig3_inertia_1", &[]),
                    row(
                        "model I = the RLS estimate of grub/rls",
                        "grub/fig3_rls_estimated",
                        &[],
                    ),
                ],
                notes: vec![
                    "Paper A (hardware, a figure without numbers): I = 0.01 tracked better than \
                     0.1, and I = 1 \"significantly decreased performance\"."
                        .into(),
                ],
            },
            Plan {
                part,
                title: "Paper A, Section III: RLS estimate of the Grub's inertia (truth 0.0999 kg·m²), seeds 1–5",
                columns: vec![
                    column("estimate kg·m²", "inertia_estimate_kg_m2", 1.0, 4),
                    column("truth kg·m²", "inertia_truth_kg_m2", 1.0, 4),
                    column("settled to ±5 % after the first step, s", "inertia_settling_s", 1.0, 2),
                ],
                rows: RLS_SEEDS
                    .iter()
                    .map(|&s| RowSpec {
                        label: format!("RLS from I = 0.01, seed {s}"),
                        job: Job::seeded("grub/rls", s),
                        paper: vec![None, None, Some(0.4)],
                        defined: usize::MAX,
                    })
                    .collect(),
                notes: vec![],
            },
        ],
        Part::Table2 => {
            let t2 = |v: &[f64]| some(v);
            vec![Plan {
                part,
                title: "Paper A, Table II: King Louie, links 2 / 3 / 4, payload unknown to the controller",
                columns: arm_columns(),
                rows: vec![
                    row(
                        "Nominal (Eq 6), steps, 0 lb",
                        "king_louie/steps_paper_nominal_0lb",
                        &t2(&[11.44, 11.39, 10.53, 7.38, 4.32, 0.64, 8.96, 8.27, 3.33]),
                    ),
                    row(
                        "MRAC/MPC, steps, 0 lb",
                        "king_louie/steps_mrac_mpc_0lb",
                        &t2(&[10.96, 12.20, 10.58, 4.04, 3.70, 0.34, 5.20, 10.77, 3.30]),
                    ),
                    row("Nominal (Eq 6), steps, 1 lb", "king_louie/steps_paper_nominal_1lb", &[]),
                    row("MRAC/MPC, steps, 1 lb", "king_louie/steps_mrac_mpc_1lb", &[]),
                    row("Nominal (Eq 6), steps, 2 lb", "king_louie/steps_paper_nominal_2lb", &[]),
                    row("MRAC/MPC, steps, 2 lb", "king_louie/steps_mrac_mpc_2lb", &[]),
                    row(
                        "Nominal (Eq 6), steps, 3 lb",
                        "king_louie/steps_paper_nominal_3lb",
                        &t2(&[14.28, 13.45, 12.03, 8.66, 4.98, 0.71, 8.80, 8.21, 3.54]),
                    ),
                    row(
                        "MRAC/MPC, steps, 3 lb",
                        "king_louie/steps_mrac_mpc_3lb",
                        &t2(&[12.35, 14.32, 10.43, 0.35, 4.52, 0.38, 5.01, 10.57, 3.33]),
                    ),
                    row(
                        "offset-free estimate (not the paper's), steps, 3 lb",
                        "king_louie/steps_nominal_3lb",
                        &[],
                    ),
                    sine_row(
                        "Nominal (Eq 6), sine, 3 lb",
                        "king_louie/sine_paper_nominal_3lb",
                        &some(&[25.28, 14.57, 11.47]),
                    ),
                    sine_row(
                        "MRAC/MPC, sine, 3 lb",
                        "king_louie/sine_mrac_mpc_3lb",
                        &some(&[20.88, 16.78, 10.82]),
                    ),
                ],
                notes: vec![
                    "Table II's step goals are not printed: the shipped steps are ±20–30° held 10 s \
                     (assumed, from Fig. 7). q_goal error and rise time are not defined for a sine."
                        .into(),
                ],
            }]
        }
        Part::PickPlace => vec![Plan {
            part,
            title: "Paper A, pick-and-place: 3 lb attached at 90 s and removed at 210 s, unannounced",
            columns: arm_columns(),
            rows: vec![
                row("Nominal (Eq 6)", "king_louie/pick_place_paper_nominal", &[]),
                row("MRAC/MPC from θ_{m=0}", "king_louie/pick_place_mrac_mpc", &[]),
                row(
                    "offset-free estimate (not the paper's)",
                    "king_louie/pick_place_nominal",
                    &[],
                ),
            ],
            notes: vec!["Paper A shows this trial as a figure (Fig. 9), without numbers.".into()],
        }],
        Part::Identify => vec![],
        Part::Table4 => {
            let paper: BTreeMap<(&str, &str), [f64; 6]> = TABLE4
                .iter()
                .map(|(e, c, v)| ((*e, *c), *v))
                .collect();
            let mut rows = Vec::new();
            for (experiment, file) in EXPERIMENTS {
                let p = |c: &str| {
                    paper[&(experiment, c)]
                        .iter()
                        .map(|v| if v.is_nan() { None } else { Some(*v) })
                        .collect::<Vec<_>>()
                };
                for (label, suffix, paper_row) in [
                    ("PID, paper gains in seconds", "pid_paper_gains", "PID"),
                    ("PID, paper gains in minutes", "pid_paper_minutes", "PID"),
                    ("PID, retuned (IMC, λ = 0.3 s)", "pid", "PID"),
                    ("ILC, p = 20", "ilc", "ILC"),
                    ("ILC, retuned", "ilc_retuned", "ILC"),
                    ("MPC single", "mpc_single", "MPC single"),
                    ("MPC dual", "mpc_dual", "MPC dual"),
                ] {
                    rows.push(RowSpec {
                        label: format!("{experiment}: {label}"),
                        job: Job::shipped(&format!("carr/{file}_{suffix}")),
                        paper: p(paper_row),
                        defined: usize::MAX,
                    });
                }
            }
            vec![Plan {
                part,
                title: "Paper B, Table 4: the simulated ankle robot (CARR)",
                columns: carr_columns(),
                rows,
                notes: vec![
                    "Paper values beside each reading of the same controller: the paper's PID \
                     beside all three PID rows, its ILC beside both ILC rows."
                        .into(),
                ],
            }]
        }
    }
}

/// Table 3's experiments and the shipped scenarios' file prefix.
const EXPERIMENTS: [(&str, &str); 5] = [
    ("X axis", "x_axis"),
    ("Y axis", "y_axis"),
    ("X and Y axes", "x_and_y"),
    ("Rapid X axis", "rapid_x"),
    ("Rapid Y axis", "rapid_y"),
];

const NA: f64 = f64::NAN;

/// Paper B Table 4: RMSE x, y, peak x, y (rad), overshoot x, y (%); NaN: N/A.
const TABLE4: [(&str, &str, [f64; 6]); 20] = [
    ("X axis", "PID", [0.0485, 0.0088, 0.1081, 0.0356, 10.4, NA]),
    ("X axis", "ILC", [0.0598, 0.0109, 0.1309, 0.0261, 8.2, NA]),
    (
        "X axis",
        "MPC single",
        [0.0294, 0.0112, 0.0654, 0.0151, 8.6, NA],
    ),
    (
        "X axis",
        "MPC dual",
        [0.0366, 0.0092, 0.0728, 0.0140, 9.1, NA],
    ),
    ("Y axis", "PID", [0.0211, 0.0461, 0.0534, 0.1077, NA, 13.5]),
    ("Y axis", "ILC", [0.0166, 0.0527, 0.0255, 0.1349, NA, 16.7]),
    (
        "Y axis",
        "MPC single",
        [0.0092, 0.0182, 0.0080, 0.0459, NA, 2.7],
    ),
    (
        "Y axis",
        "MPC dual",
        [0.0308, 0.0275, 0.0307, 0.0565, NA, 20.1],
    ),
    (
        "X and Y axes",
        "PID",
        [0.0301, 0.0214, 0.0614, 0.0542, 12.9, 6.9],
    ),
    (
        "X and Y axes",
        "ILC",
        [0.0370, 0.0354, 0.0947, 0.1076, 8.4, 26.4],
    ),
    (
        "X and Y axes",
        "MPC single",
        [0.0192, 0.0142, 0.0431, 0.0286, -0.3, 9.4],
    ),
    (
        "X and Y axes",
        "MPC dual",
        [0.0270, 0.0152, 0.0670, 0.0363, 14.8, 13.7],
    ),
    (
        "Rapid X axis",
        "PID",
        [0.0553, 0.2545, 0.1148, 0.0541, 22.8, 41.3],
    ),
    (
        "Rapid X axis",
        "ILC",
        [0.0554, 0.0389, 0.1408, 0.1023, 51.9, 48.8],
    ),
    (
        "Rapid X axis",
        "MPC single",
        [0.0248, 0.0213, 0.0436, 0.0462, -10.7, 5.1],
    ),
    (
        "Rapid X axis",
        "MPC dual",
        [0.0230, 0.0131, 0.0767, 0.0249, 18.2, 18.6],
    ),
    (
        "Rapid Y axis",
        "PID",
        [0.0277, 0.0440, 0.0571, 0.1058, 35.2, 11.9],
    ),
    (
        "Rapid Y axis",
        "ILC",
        [0.0407, 0.0481, 0.1049, 0.1213, 31.7, 39.8],
    ),
    (
        "Rapid Y axis",
        "MPC single",
        [0.0217, 0.0199, 0.0459, 0.0463, 6.6, -1.1],
    ),
    (
        "Rapid Y axis",
        "MPC dual",
        [0.0306, 0.0129, 0.0669, 0.0331, 15.8, 22.2],
    ),
];

/// The runs of `parts`, in order, each once.
fn jobs_of(parts: &[Part]) -> Vec<Job> {
    let mut jobs: Vec<Job> = Vec::new();
    let mut add = |j: Job| {
        if !jobs.contains(&j) {
            jobs.push(j);
        }
    };
    for part in parts {
        for plan in plans(*part) {
            for r in plan.rows {
                add(r.job);
            }
        }
        // The identification is what every CARR run does first (cached per process):
        // one run reports all three models, for each swarm.
        if *part == Part::Identify {
            add(Job::shipped("carr/x_axis_mpc_dual"));
            add(paper_swarm_job());
        }
    }
    jobs
}

fn load_job(
    job: &Job,
    extra: &[Override],
    log_dir: Option<&Path>,
) -> Result<ScenarioFile, RunError> {
    let mut sets = extra.to_vec();
    for (k, v) in &job.sets {
        sets.push(
            format!("{k}={v}")
                .parse()
                .map_err(|e: String| RunError::Runtime(e))?,
        );
    }
    if let Some(s) = job.seed {
        sets.push(Override {
            key: "seed".into(),
            value: toml::Value::Integer(s as i64),
        });
    }
    let mut file = ScenarioFile::load(&job.scenario, &sets)?;
    match log_dir {
        Some(dir) => file.scenario.log.path = Some(dir.join(format!("{}.mcap", job.key()))),
        None => file.scenario.log.mcap = Some(false),
    }
    Ok(file)
}

/// Runs `parts`: every scenario they need, `jobs` at a time, logs into `log_dir`
/// (none without one). `progress(done, total)` hears about finished runs.
pub fn reproduce(
    parts: &[Part],
    log_dir: Option<&Path>,
    jobs: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Reproduction, RunError> {
    let mut parts = parts.to_vec();
    parts.sort();
    parts.dedup();
    let list = jobs_of(&parts);
    let files: Vec<ScenarioFile> = list
        .iter()
        .map(|j| load_job(j, &[], log_dir))
        .collect::<Result<_, _>>()?;
    let total = list.len();
    let options = RunOptions {
        out_dir: None,
        no_log: log_dir.is_none(),
        live: None,
        keep_ticks: true,
    };
    let outputs = run_many(&files, &options, jobs, &|done, _| progress(done, total));
    let mut runs: BTreeMap<Job, RunOutput> = BTreeMap::new();
    let mut logs = Vec::new();
    for (job, out) in list.into_iter().zip(outputs) {
        let out = out?;
        logs.extend(out.log.clone());
        runs.insert(job, out);
    }
    let mut sections = Vec::new();
    let mut findings = Vec::new();
    for part in &parts {
        for plan in plans(*part) {
            sections.push(section(&plan, &runs));
        }
        match part {
            Part::Table1 => findings.push(c2(&runs)),
            Part::Fig3 => findings.push(c1(&runs)),
            Part::Table2 => findings.push(c3(&runs)),
            Part::PickPlace => findings.push(c4(&runs)),
            Part::Identify => {
                let (s, f) = identification(&runs, jobs);
                sections.extend(s);
                findings.push(f);
            }
            Part::Table4 => {
                findings.push(c6(&runs));
                findings.push(c7(&runs));
            }
        }
    }
    findings.sort_by_key(|f| f.id);
    let figures = figures(&parts, &runs);
    Ok(Reproduction {
        sections,
        findings,
        runs: total,
        logs,
        figures,
    })
}

fn metric(out: &RunOutput, name: &str) -> f64 {
    out.metrics.get(name).unwrap_or(f64::NAN)
}

fn section(plan: &Plan, runs: &BTreeMap<Job, RunOutput>) -> Section {
    let rows = plan
        .rows
        .iter()
        .map(|r| {
            let out = &runs[&r.job];
            Row {
                label: r.label.clone(),
                scenario: r.job.scenario.clone(),
                ours: plan
                    .columns
                    .iter()
                    .enumerate()
                    .map(|(i, c)| {
                        if i < r.defined {
                            metric(out, &c.metric) * c.scale
                        } else {
                            f64::NAN
                        }
                    })
                    .collect(),
                paper: (0..plan.columns.len())
                    .map(|i| r.paper.get(i).copied().flatten())
                    .collect(),
                oscillating: metric(out, "oscillating") == 1.0,
            }
        })
        .collect();
    let scenarios: Vec<String> = {
        let mut v: Vec<String> = plan.rows.iter().map(|r| r.job.scenario.clone()).collect();
        v.dedup();
        v
    };
    Section {
        part: plan.part,
        title: plan.title.into(),
        command: format!("softctl run {}", scenarios.join(" ")),
        columns: plan.columns.iter().map(|c| c.title.clone()).collect(),
        digits: plan.columns.iter().map(|c| c.digits).collect(),
        rows,
        notes: plan.notes.clone(),
    }
}

fn job_metric(runs: &BTreeMap<Job, RunOutput>, scenario: &str, name: &str) -> f64 {
    metric(&runs[&Job::shipped(scenario)], name)
}

fn c1(runs: &BTreeMap<Job, RunOutput>) -> Finding {
    let mut within = 0;
    let mut parts = Vec::new();
    for s in RLS_SEEDS {
        let out = &runs[&Job::seeded("grub/rls", s)];
        let settle = metric(out, "inertia_settling_s");
        let est = metric(out, "inertia_estimate_kg_m2");
        let truth = metric(out, "inertia_truth_kg_m2");
        if settle <= 0.4 {
            within += 1;
        }
        parts.push(format!(
            "seed {s}: ends {:+.1} %, settled {}",
            100.0 * (est / truth - 1.0),
            if settle.is_finite() {
                format!("{settle:.2} s after the first step")
            } else {
                "never".into()
            }
        ));
    }
    Finding {
        id: "C1",
        claim:
            "Paper A: RLS estimates the Grub's inertia within ±5 % in 0.4 s after the first step.",
        verdict: match within {
            5 => Verdict::Reproduced,
            0 => Verdict::NotReproduced,
            _ => Verdict::Partly,
        },
        detail: format!(
            "{within} of 5 seeds settle within ±5 % in 0.4 s ({}).",
            parts.join("; ")
        ),
    }
}

fn c2(runs: &BTreeMap<Job, RunOutput>) -> Finding {
    let get = |s: &str, m: &str| job_metric(runs, s, m) * DEG;
    let (rn, qn) = (
        get("grub/table1_nominal", "rms_error_rad"),
        get("grub/table1_nominal", "goal_error_rad"),
    );
    let (rm, qm) = (
        get("grub/table1_mrac_mpc", "rms_error_rad"),
        get("grub/table1_mrac_mpc", "goal_error_rad"),
    );
    let better = rm < rn && qm < qn;
    let (wn, wqn) = (
        get("grub/wrong_model_nominal", "rms_error_rad"),
        get("grub/wrong_model_nominal", "goal_error_rad"),
    );
    let (wm, wqm) = (
        get("grub/wrong_model_mrac_mpc", "rms_error_rad"),
        get("grub/wrong_model_mrac_mpc", "goal_error_rad"),
    );
    Finding {
        id: "C2",
        claim: "Paper A Table I: MRAC/MPC tracks better than nominal MPC on the Grub with 3 lb \
                (RMS 15.90° vs 17.22°, q_goal 2.10° vs 2.94°).",
        verdict: if better {
            Verdict::Reproduced
        } else {
            Verdict::NotReproduced
        },
        detail: format!(
            "RMS {rm:.2}° vs {rn:.2}°, q_goal {qm:.3}° vs {qn:.3}° (MRAC/MPC vs nominal). The \
             controller's model has I = 0.1 kg·m² (truth 0.0999) and the truth's joint differs \
             from it (stiffness +10 %, torque constants −10 %, friction 0.05 N·m), but the \
             20 Hz MPC absorbs that, so nominal MPC leaves little for MRAC to correct, and \
             MRAC/MPC tracks the slower reference model. With the model identified without \
             the payload (grub/wrong_model_*) MRAC/MPC wins on both: RMS {wm:.2}° vs {wn:.2}°, \
             q_goal {wqm:.2}° vs {wqn:.2}°."
        ),
    }
}

fn mean_goal_error(runs: &BTreeMap<Job, RunOutput>, scenario: &str) -> (f64, [f64; 3]) {
    let e: [f64; 3] = core::array::from_fn(|i| {
        job_metric(runs, scenario, &format!("link{}.goal_error_rad", i + 2)) * DEG
    });
    (e.iter().sum::<f64>() / 3.0, e)
}

fn c3(runs: &BTreeMap<Job, RunOutput>) -> Finding {
    let (n, ne) = mean_goal_error(runs, "king_louie/steps_paper_nominal_3lb");
    let (m, me) = mean_goal_error(runs, "king_louie/steps_mrac_mpc_3lb");
    let cut = 1.0 - m / n;
    let paper_cut = 1.0 - (0.35 + 4.52 + 0.38) / (8.66 + 4.98 + 0.71);
    Finding {
        id: "C3",
        claim: "Paper A Table II: with 3 lb, MRAC/MPC cuts the q_goal error by about 50 % \
                against nominal (the paper's rows: 63 % on the mean of links 2–4).",
        verdict: if cut >= 0.5 {
            Verdict::Reproduced
        } else {
            Verdict::NotReproduced
        },
        detail: format!(
            "Mean q_goal error {m:.2}° (links {:.2} / {:.2} / {:.2}) against {n:.2}° ({:.2} / \
             {:.2} / {:.2}): {:.0} % lower (paper {:.0} %), with Γ on each link's own gravity \
             entry only, sized for a 4 s adaptation time constant, and the linearised split \
             (both departures from the paper). Ω corrects the payload's gravity, not its \
             inertia (link 2's triples with 3 lb); link 2's largest angle is {:.0}° for goals \
             within ±25°. The offset-free estimate (not the paper's) cuts the error by \
             {:.0} %.",
            me[0],
            me[1],
            me[2],
            ne[0],
            ne[1],
            ne[2],
            100.0 * cut,
            100.0 * paper_cut,
            job_metric(
                runs,
                "king_louie/steps_mrac_mpc_3lb",
                "link2.peak_angle_rad"
            ) * DEG,
            100.0 * (1.0 - mean_goal_error(runs, "king_louie/steps_nominal_3lb").0 / n),
        ),
    }
}

/// `|q − q_goal|` of links 2–4 at the first tick at or after `t`, averaged, degrees.
fn error_at(out: &RunOutput, t: f64) -> f64 {
    let k = out.memory.t().iter().position(|s| *s >= t - 1e-9);
    let link = |n: usize| -> Option<f64> {
        let k = k?;
        let q = out.memory.column(STATE, &format!("q{n}_rad"))?;
        let goal = out.memory.column(REFERENCE, &format!("q_goal{n}_rad"))?;
        Some((q.get(k)? - goal.get(k)?).abs())
    };
    (2..5).map(|n| link(n).unwrap_or(f64::NAN)).sum::<f64>() * DEG / 3.0
}

fn c4(runs: &BTreeMap<Job, RunOutput>) -> Finding {
    let (n, _) = mean_goal_error(runs, "king_louie/pick_place_paper_nominal");
    let (m, _) = mean_goal_error(runs, "king_louie/pick_place_mrac_mpc");
    let (o, _) = mean_goal_error(runs, "king_louie/pick_place_nominal");
    // 3 lb attached at 90 s and removed at 210 s; 20 s after each is the end of the
    // second 10 s hold after it.
    let at = |scenario: &str, t: f64| error_at(&runs[&Job::shipped(scenario)], t - 0.01);
    let (m1, n1) = (
        at("king_louie/pick_place_mrac_mpc", 110.0),
        at("king_louie/pick_place_paper_nominal", 110.0),
    );
    let (m2, n2) = (
        at("king_louie/pick_place_mrac_mpc", 230.0),
        at("king_louie/pick_place_paper_nominal", 230.0),
    );
    Finding {
        id: "C4",
        claim: "Paper A: in the pick-and-place trial MRAC/MPC recovers its accuracy after the \
                unannounced 3 lb is attached and after it is removed.",
        verdict: if m < 0.5 * n && m1 < 1.0 && m1 < n1 && m2 < 1.0 && m2 < n2 {
            Verdict::Reproduced
        } else {
            Verdict::NotReproduced
        },
        detail: format!(
            "Mean q_goal error over links 2–4 and all steps: MRAC/MPC {m:.2}°, nominal (Eq 6) \
             {n:.2}°; the offset-free estimate (not the paper's) {o:.2}°. 20 s after the \
             pick-up MRAC/MPC is {m1:.2}° off (nominal {n1:.2}°), 20 s after the put-down \
             {m2:.2}° (nominal {n2:.2}°)."
        ),
    }
}

/// The axes an experiment moves (amplitude > 0).
fn moving_axes(experiment: &str) -> Vec<usize> {
    match experiment {
        "X axis" => vec![0],
        "Y axis" => vec![1],
        _ => vec![0, 1],
    }
}

fn c6(runs: &BTreeMap<Job, RunOutput>) -> Finding {
    let rmse = |file: &str, suffix: &str, axis: usize| {
        job_metric(
            runs,
            &format!("carr/{file}_{suffix}"),
            ["rmse_x_rad", "rmse_y_rad"][axis],
        )
    };
    let mut lines = Vec::new();
    let mut against_retuned = 0;
    for (pid, name) in [
        ("pid_paper_gains", "paper gains in seconds"),
        ("pid_paper_minutes", "paper gains in minutes"),
        ("pid", "the retuned PID"),
    ] {
        let mut wins = 0;
        for (experiment, file) in EXPERIMENTS {
            let beats = moving_axes(experiment).iter().all(|&a| {
                let mpc = rmse(file, "mpc_single", a).min(rmse(file, "mpc_dual", a));
                mpc < rmse(file, pid, a)
            });
            wins += usize::from(beats);
        }
        if pid == "pid" {
            against_retuned = wins;
        }
        lines.push(format!("{wins} of 5 against {name}"));
    }
    Finding {
        id: "C6",
        claim:
            "Paper B Table 4: an MPC has a lower RMSE than PID on the moving axis in at least 4 \
                of the 5 experiments.",
        verdict: if against_retuned >= 4 {
            Verdict::Reproduced
        } else {
            Verdict::NotReproduced
        },
        detail: format!(
            "The better MPC beats PID on every moving axis in {}. The paper's gains (either \
             reading) do not track on the simulated CARR, so the retuned PID is the fair \
             comparison.",
            lines.join(", ")
        ),
    }
}

/// RMSE of `axis` in each wavelength of `period` seconds of a CARR run.
fn rmse_per_wavelength(out: &RunOutput, axis: &str, period: f64) -> Vec<f64> {
    let field = format!("theta_{axis}_rad");
    let s = out
        .memory
        .column(crate::engine::REFERENCE, &field)
        .unwrap_or_default();
    let y = out
        .memory
        .column(crate::engine::MEASUREMENT, &field)
        .unwrap_or_default();
    let n = (period / out.dt_control).round() as usize;
    if n == 0 {
        return Vec::new();
    }
    s.chunks_exact(n)
        .zip(y.chunks_exact(n))
        .map(|(s, y)| crate::metrics::rms_error(s, y))
        .collect()
}

fn c7(runs: &BTreeMap<Job, RunOutput>) -> Finding {
    let mut lines = Vec::new();
    let mut falls_paper = 0;
    for (experiment, file, axis) in [("X axis", "x_axis", "x"), ("Y axis", "y_axis", "y")] {
        for (suffix, name) in [("ilc", "p = 20"), ("ilc_retuned", "retuned")] {
            let out = &runs[&Job::shipped(&format!("carr/{file}_{suffix}"))];
            // 0.05 Hz: one iteration is one 20 s wavelength; the first is left out.
            let w = rmse_per_wavelength(out, axis, 20.0);
            if w.len() < 3 {
                continue;
            }
            let (first, last) = (w[1], w[w.len() - 1]);
            if suffix == "ilc" && last < first {
                falls_paper += 1;
            }
            lines.push(format!(
                "{experiment}, ILC {name}: {first:.4} → {last:.4} rad over wavelengths 2–{}",
                w.len()
            ));
        }
    }
    Finding {
        id: "C7",
        claim: "Paper B: ILC's tracking error falls from its first to its last counted wavelength.",
        verdict: match falls_paper {
            2 => Verdict::Reproduced,
            0 => Verdict::NotReproduced,
            _ => Verdict::Partly,
        },
        detail: format!(
            "{}. With p = 20 the learning gain times the plant's gain is far above 2, so the \
             error grows; the retuned gain (half the inverse of the identified static gain) \
             meets the convergence condition.",
            lines.join("; ")
        ),
    }
}

/// Paper B Table 2 beside the simulated CARR's identification, and PSO on noise-free
/// Eq 8 data (C5).
fn identification(runs: &BTreeMap<Job, RunOutput>, jobs: usize) -> (Vec<Section>, Finding) {
    let columns = [
        "P₁ 1/s²",
        "P₂ 1/s",
        "P₃",
        "static gain P₃/P₁",
        "ω_n = √P₁ rad/s",
    ];
    let derived = |m: &PamLinear| vec![m.p1, m.p2, m.p3, m.p3 / m.p1, m.p1.sqrt()];
    let mut rows = Vec::new();
    for (job, swarm) in [
        (
            Job::shipped("carr/x_axis_mpc_dual"),
            "constriction 50 × 300 (the controllers' default)",
        ),
        (paper_swarm_job(), "paper B's swarm, 50 × 20"),
    ] {
        let out = &runs[&job];
        for (name, paper) in [
            ("single", PamLinear::SINGLE),
            ("upper", PamLinear::UPPER),
            ("lower", PamLinear::LOWER),
        ] {
            let ours = PamLinear {
                p1: metric(out, &format!("{name}_p1")),
                p2: metric(out, &format!("{name}_p2")),
                p3: metric(out, &format!("{name}_p3")),
            };
            rows.push(Row {
                label: format!("{name}, {swarm}"),
                scenario: job.scenario.clone(),
                ours: derived(&ours),
                paper: derived(&paper).into_iter().map(Some).collect(),
                oscillating: false,
            });
        }
    }
    let gain_err = (rows[0].ours[3] / rows[0].paper[3].unwrap_or(f64::NAN) - 1.0) * 100.0;
    let wn_err = (rows[0].ours[4] / rows[0].paper[4].unwrap_or(f64::NAN) - 1.0) * 100.0;
    let table2 = Section {
        part: Part::Identify,
        title: "Paper B, Table 2: Eq 8 identified by PSO on the simulated CARR".into(),
        command: "softctl run carr/x_axis_mpc_dual [--set controller.models.budget='\"paper\"']"
            .into(),
        columns: columns.iter().map(|c| c.to_string()).collect(),
        digits: vec![3, 3, 3, 2, 2],
        rows,
        notes: vec![format!(
            "The single model's static gain is {gain_err:+.0} % and its natural frequency \
             {wn_err:+.0} % off Table 2's. The truth plant's linkage stiffness (unpublished) \
             is calibrated for the gain; the natural frequency cannot be: the 0.05 Hz \
             excitation fixes the gain and the phase at one frequency, two numbers for \
             three parameters, and P₁ runs to its search bound."
        )],
    };
    // C5: noise-free Eq 8 data from Table 2's models.
    let single = synthetic::single_model();
    let dual = synthetic::dual_model();
    let rel = |fit: &PamLinear, truth: &PamLinear| {
        let (a, b) = (fit.to_array(), truth.to_array());
        (0..3)
            .map(|i| ((a[i] - b[i]) / b[i]).abs())
            .fold(0.0, f64::max)
    };
    let budgets: Vec<(&str, PsoSettings)> = vec![
        (
            "paper: W = 0.9, C₁ = C₂ = 2, 50 × 20",
            PsoSettings::default(),
        ),
        (
            "constriction, 50 × 100",
            PsoSettings {
                iterations: 100,
                ..PsoSettings::constriction()
            },
        ),
        (
            "constriction, 50 × 300",
            PsoSettings {
                iterations: 300,
                ..PsoSettings::constriction()
            },
        ),
    ];
    let seeds = [0u64, 1, 2];
    let tasks: Vec<(usize, u64)> = (0..budgets.len())
        .flat_map(|b| seeds.iter().map(move |s| (b, *s)))
        .collect();
    let results: Vec<(f64, f64)> = parallel_map(&tasks, jobs, |&(b, seed)| {
        let settings = IdentifySettings {
            pso: PsoSettings {
                seed,
                ..budgets[b].1
            },
            ..IdentifySettings::default()
        };
        let s = identify_single::<50, 4>(&single.recording(), &settings)
            .map(|f| rel(&f.model, &PamLinear::SINGLE))
            .unwrap_or(f64::NAN);
        let d = identify_dual::<50>(&dual.upper(), &dual.lower(), &settings)
            .map(|f| {
                rel(&f.upper.model, &PamLinear::UPPER).max(rel(&f.lower.model, &PamLinear::LOWER))
            })
            .unwrap_or(f64::NAN);
        (s, d)
    });
    let mut synth_rows = Vec::new();
    let mut reaching = None;
    for (b, (name, _)) in budgets.iter().enumerate() {
        let r: Vec<(f64, f64)> = tasks
            .iter()
            .zip(&results)
            .filter(|(t, _)| t.0 == b)
            .map(|(_, r)| *r)
            .collect();
        let worst_s = r.iter().map(|x| x.0).fold(0.0, f64::max) * 100.0;
        let worst_d = r.iter().map(|x| x.1).fold(0.0, f64::max) * 100.0;
        if reaching.is_none() && worst_s < 1.0 && worst_d < 1.0 {
            reaching = Some(*name);
        }
        synth_rows.push(Row {
            label: (*name).into(),
            scenario: String::new(),
            ours: vec![worst_s, worst_d],
            paper: vec![None, None],
            oscillating: false,
        });
    }
    let paper_worst = synth_rows[0].ours[0].max(synth_rows[0].ours[1]);
    let synth = Section {
        part: Part::Identify,
        title: "PSO on noise-free Eq 8 data from Table 2's models (40 s at 100 Hz, seeds 0–2)"
            .into(),
        command: "cargo test -p softctl-adapt identify".into(),
        columns: vec![
            "single: worst parameter error %".into(),
            "dual: worst parameter error %".into(),
        ],
        digits: vec![2, 2],
        rows: synth_rows,
        notes: vec![],
    };
    let finding = Finding {
        id: "C5",
        claim: "Paper B: PSO (W = 0.9, C₁ = C₂ = 2, 50 particles × 20 iterations) identifies \
                Table 2's models.",
        verdict: if paper_worst < 1.0 {
            Verdict::Reproduced
        } else {
            Verdict::NotReproduced
        },
        detail: format!(
            "On noise-free data from Table 2's own models the paper's swarm leaves parameter \
             errors up to {paper_worst:.0} % (seeds 0–2): at W = 0.9 with C₁ = C₂ = 2 the \
             swarm is still exploring after 20 iterations. {}",
            match reaching {
                Some(b) =>
                    format!("The smallest budget tried that reaches 1 % on every seed: {b}."),
                None => "No budget tried reaches 1 % on every seed.".into(),
            }
        ),
    };
    (vec![table2, synth], finding)
}

/// `f` over `items` on `jobs` threads, results in order.
fn parallel_map<T: Sync, R: Send + Default + Clone>(
    items: &[T],
    jobs: usize,
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Mutex;
    let next = AtomicUsize::new(0);
    let out = Mutex::new(vec![R::default(); items.len()]);
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, items.len().max(1)) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= items.len() {
                    break;
                }
                let r = f(&items[i]);
                if let Ok(mut o) = out.lock() {
                    o[i] = r;
                }
            });
        }
    });
    out.into_inner().unwrap_or_default()
}

/// The runs of `lines` (`(scenario, label)`) that ran.
fn pick<'a>(
    runs: &'a BTreeMap<Job, RunOutput>,
    lines: &[(&str, &'a str)],
) -> Vec<(&'a RunOutput, &'a str)> {
    lines
        .iter()
        .filter_map(|(s, label)| runs.get(&Job::shipped(s)).map(|out| (out, *label)))
        .collect()
}

/// Paper A's figure (Table I and Table II with 3 lb) and paper B's (Table 4's X axis and
/// Rapid X), for the parts that ran.
fn figures(parts: &[Part], runs: &BTreeMap<Job, RunOutput>) -> Vec<(String, Figure)> {
    use crate::engine::{MEASUREMENT, REFERENCE, STATE};
    let mut out = Vec::new();
    let mut a = Vec::new();
    if parts.contains(&Part::Table1) {
        a.push(panel(
            "Table I: the Grub with 3 lb",
            "q (°)",
            &pick(
                runs,
                &[
                    ("grub/table1_nominal", "nominal MPC"),
                    ("grub/table1_mrac_mpc", "MRAC/MPC"),
                ],
            ),
            (REFERENCE, "q_goal_rad"),
            (STATE, "q_rad"),
            DEG,
        ));
    }
    if parts.contains(&Part::Table2) {
        let lines = pick(
            runs,
            &[
                ("king_louie/steps_paper_nominal_3lb", "nominal (Eq 6)"),
                ("king_louie/steps_mrac_mpc_3lb", "MRAC/MPC"),
                ("king_louie/steps_nominal_3lb", "offset-free (not paper's)"),
            ],
        );
        for link in 2..=4 {
            a.push(panel(
                &format!("Table II: King Louie link {link}, 3 lb unknown"),
                &format!("q{link} (°)"),
                &lines,
                (REFERENCE, &format!("q_goal{link}_rad")),
                (STATE, &format!("q{link}_rad")),
                DEG,
            ));
        }
    }
    if !a.is_empty() {
        out.push((
            "paper_a.png".to_string(),
            Figure {
                title: "Paper A in simulation: goal and joint angle".into(),
                columns: 2,
                panels: a,
            },
        ));
    }
    if parts.contains(&Part::Table4) {
        let names: Vec<(String, &str)> = ["x_axis", "rapid_x"]
            .iter()
            .flat_map(|e| {
                [
                    ("pid", "PID retuned"),
                    ("ilc_retuned", "ILC retuned"),
                    ("mpc_single", "MPC single"),
                    ("mpc_dual", "MPC dual"),
                ]
                .map(|(s, l)| (format!("carr/{e}_{s}"), l))
            })
            .collect();
        let lines = |e: &str| {
            let wanted: Vec<(&str, &str)> = names
                .iter()
                .filter(|(s, _)| s.starts_with(&format!("carr/{e}_")))
                .map(|(s, l)| (s.as_str(), *l))
                .collect();
            pick(runs, &wanted)
        };
        let x_axis = lines("x_axis");
        let mut b = vec![panel(
            "Table 4, X axis: theta_x",
            "theta_x (rad)",
            x_axis.get(2..3).unwrap_or(&[]),
            (REFERENCE, "theta_x_rad"),
            (MEASUREMENT, "theta_x_rad"),
            1.0,
        )];
        for (e, title, axis) in [
            ("x_axis", "Table 4, X axis: theta_x error", "x"),
            ("rapid_x", "Table 4, Rapid X axis: theta_x error", "x"),
            ("rapid_x", "Table 4, Rapid X axis: theta_y error", "y"),
        ] {
            let field = format!("theta_{axis}_rad");
            b.push(error_panel(
                title,
                &format!("setpoint - theta_{axis} (rad)"),
                &lines(e),
                (REFERENCE, &field),
                (MEASUREMENT, &field),
            ));
        }
        out.push((
            "paper_b.png".to_string(),
            Figure {
                title: "Paper B in simulation: footplate angle and tracking error".into(),
                columns: 2,
                panels: b,
            },
        ));
    }
    out
}

fn cell(v: f64, digits: usize) -> String {
    if v.is_nan() {
        "—".into()
    } else {
        format!("{v:.digits$}")
    }
}

/// The tables and findings as markdown: each simulated value with the paper's in
/// brackets.
pub fn markdown(r: &Reproduction) -> String {
    let mut s = String::new();
    for sec in &r.sections {
        let _ = writeln!(s, "### {}\n", sec.title);
        let _ = writeln!(s, "`{}`\n", sec.command);
        let _ = writeln!(s, "| | {} |", sec.columns.join(" | "));
        let _ = writeln!(s, "|---|{}", "---|".repeat(sec.columns.len()));
        for row in &sec.rows {
            let cells: Vec<String> = row
                .ours
                .iter()
                .zip(&row.paper)
                .zip(&sec.digits)
                .map(|((o, p), d)| match p {
                    Some(p) => format!("{} [{}]", cell(*o, *d), cell(*p, *d)),
                    None => cell(*o, *d),
                })
                .collect();
            let flag = if row.oscillating { " (osc)" } else { "" };
            let _ = writeln!(s, "| {}{flag} | {} |", row.label, cells.join(" | "));
        }
        for n in &sec.notes {
            let _ = writeln!(s, "\n{n}");
        }
        s.push('\n');
    }
    if !r.findings.is_empty() {
        let _ = writeln!(s, "### Findings\n");
        for f in &r.findings {
            let _ = writeln!(
                s,
                "- **{} — {}** {} {}",
                f.id,
                f.verdict.name(),
                f.claim,
                f.detail
            );
        }
        s.push('\n');
    }
    for (name, figure) in &r.figures {
        let _ = writeln!(s, "![{}]({name})\n", figure.title);
    }
    let _ = writeln!(
        s,
        "Simulated values first, the paper's hardware values in brackets; \"(osc)\": the \
         run was flagged as a sustained oscillation (over ±2°, or ±0.035 rad). {} closed-loop runs.",
        r.runs
    );
    s
}

/// The reproduction as JSON.
pub fn json(r: &Reproduction) -> serde_json::Value {
    let num = |v: f64| {
        if v.is_finite() {
            serde_json::json!(v)
        } else {
            serde_json::Value::Null
        }
    };
    serde_json::json!({
        "runs": r.runs,
        "logs": r.logs.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "sections": r.sections.iter().map(|s| serde_json::json!({
            "part": s.part.name(),
            "title": s.title,
            "command": s.command,
            "columns": s.columns,
            "rows": s.rows.iter().map(|row| serde_json::json!({
                "label": row.label,
                "scenario": row.scenario,
                "ours": row.ours.iter().map(|v| num(*v)).collect::<Vec<_>>(),
                "paper": row.paper.iter().map(|v| v.map_or(serde_json::Value::Null, num)).collect::<Vec<_>>(),
                "oscillating": row.oscillating,
            })).collect::<Vec<_>>(),
            "notes": s.notes,
        })).collect::<Vec<_>>(),
        "findings": r.findings.iter().map(|f| serde_json::json!({
            "id": f.id,
            "claim": f.claim,
            "verdict": f.verdict.name(),
            "detail": f.detail,
        })).collect::<Vec<_>>(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_parse_by_name_and_all_names_every_part() {
        assert_eq!(Part::parse("all").unwrap(), ALL.to_vec());
        for p in ALL {
            assert_eq!(Part::parse(p.name()).unwrap(), vec![p]);
        }
        assert!(Part::parse("table3").is_err());
    }

    #[test]
    fn every_row_names_a_shipped_scenario_and_has_a_paper_value_per_column_at_most() {
        for part in ALL {
            for plan in plans(part) {
                for r in &plan.rows {
                    assert!(
                        crate::shipped::find(&r.job.scenario).is_some(),
                        "{}",
                        r.job.scenario
                    );
                    assert!(r.paper.len() <= plan.columns.len(), "{}", r.label);
                }
            }
        }
        // Table 4 as printed: five experiments × four controllers, N/A only on a held axis.
        assert_eq!(TABLE4.len(), 20);
        for (experiment, _) in EXPERIMENTS {
            let rows: Vec<_> = TABLE4.iter().filter(|r| r.0 == experiment).collect();
            assert_eq!(rows.len(), 4, "{experiment}");
            for (_, _, v) in rows {
                let held: Vec<usize> = (0..2)
                    .filter(|a| !moving_axes(experiment).contains(a))
                    .collect();
                for a in 0..2 {
                    assert_eq!(v[4 + a].is_nan(), held.contains(&a), "{experiment}");
                }
            }
        }
    }

    #[test]
    fn a_row_prints_its_value_beside_the_papers_and_json_has_null_for_undefined() {
        let r = Reproduction {
            sections: vec![Section {
                part: Part::Table1,
                title: "T".into(),
                command: "softctl run x".into(),
                columns: vec!["a".into(), "b".into()],
                digits: vec![2, 1],
                rows: vec![Row {
                    label: "row".into(),
                    scenario: "x".into(),
                    ours: vec![1.234, f64::NAN],
                    paper: vec![Some(2.0), None],
                    oscillating: true,
                }],
                notes: vec![],
            }],
            findings: vec![],
            runs: 1,
            logs: vec![],
            figures: vec![],
        };
        let md = markdown(&r);
        assert!(md.contains("| row (osc) | 1.23 [2.00] | — |"), "{md}");
        let j = json(&r);
        assert_eq!(
            j["sections"][0]["rows"][0]["ours"],
            serde_json::json!([1.234, null])
        );
        assert_eq!(
            j["sections"][0]["rows"][0]["paper"],
            serde_json::json!([2.0, null])
        );
    }
}
