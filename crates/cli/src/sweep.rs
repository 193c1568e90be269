//! Sweeps: one base scenario run over a grid (every combination) or a list of key
//! overrides, every point in parallel, one row of metrics per point.
//!
//! ```toml
//! base = "king_louie/steps_nominal_3lb"   # a scenario file (relative to this one) or a shipped name
//! jobs = 2                                 # optional: parallel runs (default: the cores)
//! log = false                              # optional: one MCAP log per point (default off)
//!
//! [grid]                                   # every combination of these keys' values
//! "plant.payload_lb" = [0.0, 1.5, 3.0]
//! "controller.kind" = ["nominal", "mrac-mpc"]
//!
//! [[points]]                               # and/or explicit points: a table of overrides each
//! "plant.payload_lb" = 0.75
//! seed = 4
//! ```
//!
//! A sweep can instead be made of other sweeps, run as one: their points share the
//! workers (one robot's short runs fill the tail of another's long ones) and one table.
//!
//! ```toml
//! parts = ["envelope_grub.toml", "envelope_king_louie_nominal_mrac.toml"]   # relative to this file
//! ```
//!
//! The table has a column `point`, `sweep` (a sweep of parts only: the part's file
//! stem), one per swept key (its value as TOML; empty where a point's part does not
//! sweep it), `status` (`ok`, or the error of a point that failed: a bad override fails
//! its own row only), and one column per metric, in the order the first run that has it
//! names them.

use crate::plot::{Figure, Panel, Series};
use crate::robots::RunOptions;
use crate::scenario::{Override, ScenarioError, ScenarioFile};
use serde::Deserialize;
use std::borrow::Cow;
use std::path::{Path, PathBuf};

/// A sweep file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// The base scenario: a file (relative to the sweep file) or a shipped name.
    /// Required unless the sweep is made of `parts`.
    #[serde(default)]
    pub base: Option<String>,
    /// Other sweep files (relative to this one) whose points this sweep runs, in order,
    /// each on its own base: in place of `base`, a grid and points. A part's own `jobs`,
    /// `log` and `[plot]` are not used (this file's are), and a part cannot have parts.
    #[serde(default)]
    pub parts: Vec<String>,
    /// Parallel runs (default: the cores).
    #[serde(default)]
    pub jobs: Option<usize>,
    /// Write one log per point (default false).
    #[serde(default)]
    pub log: bool,
    /// Keys and the values each takes; every combination is a point.
    #[serde(default)]
    pub grid: toml::Table,
    /// Explicit points, each a table of `key = value` overrides.
    #[serde(default)]
    pub points: Vec<toml::Table>,
    /// The summary plot (default: the first numeric swept key other than `seed`
    /// against the runs' goal errors).
    #[serde(default)]
    pub plot: Option<PlotSpec>,
}

/// What a sweep's summary plot draws: `y` against `x`, one line per combination of the
/// other swept keys (`seed` averaged out).
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlotSpec {
    /// The swept key on the x axis (its values must be numbers).
    #[serde(default)]
    pub x: Option<String>,
    /// Metrics, one panel each (default: every `…goal_error_rad`, else `rmse_x_rad`
    /// and `rmse_y_rad`).
    #[serde(default)]
    pub y: Vec<String>,
}

/// One point: its base scenario and its overrides.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    /// The base scenario's path as given to the loader (a file, or a shipped name).
    pub base: PathBuf,
    /// The part of a sweep of parts the point comes from (its file stem).
    pub part: Option<String>,
    /// `(key, value)` pairs applied to the base.
    pub overrides: Vec<(String, toml::Value)>,
}

/// The table of a sweep: one row per point.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Table {
    /// Column names: `point`, the swept keys, `status`, then the metrics.
    pub columns: Vec<String>,
    /// Rows of cells, as text (numbers in Rust's shortest round-trip form; NaN empty).
    pub rows: Vec<Vec<String>>,
}

impl Table {
    /// The table as CSV (RFC 4180 quoting).
    pub fn csv(&self) -> String {
        let quote = |c: &str| {
            if c.contains([',', '"', '\n']) {
                format!("\"{}\"", c.replace('"', "\"\""))
            } else {
                c.to_string()
            }
        };
        let mut out = String::new();
        for row in std::iter::once(&self.columns).chain(&self.rows) {
            let cells: Vec<String> = row.iter().map(|c| quote(c)).collect();
            out.push_str(&cells.join(","));
            out.push('\n');
        }
        out
    }

    /// The column named `name`, as numbers (NaN where a cell is not one).
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let k = self.columns.iter().position(|c| c == name)?;
        Some(
            self.rows
                .iter()
                .map(|r| r[k].parse().unwrap_or(f64::NAN))
                .collect(),
        )
    }
}

impl Table {
    /// The summary plot of the sweep `keys` made: each of `spec`'s metrics against its
    /// `x` key, one line per combination of the other swept keys, averaged over `seed`
    /// (rows that failed left out). `None` when no swept key is numeric.
    pub fn figure(&self, keys: &[String], spec: &PlotSpec, title: &str) -> Option<Figure> {
        let status = self.columns.iter().position(|c| c == "status")?;
        let rows: Vec<&Vec<String>> = self.rows.iter().filter(|r| r[status] == "ok").collect();
        let key_col = |k: &str| self.columns.iter().position(|c| c == k);
        // Numeric: every row that has the key (a part may not sweep it) holds a number.
        let numeric = |k: &str| {
            key_col(k).is_some_and(|c| {
                let mut cells = rows.iter().map(|r| &r[c]).filter(|v| !v.is_empty());
                cells.clone().next().is_some() && cells.all(|v| v.parse::<f64>().is_ok())
            })
        };
        let x = match &spec.x {
            Some(x) => x.clone(),
            None => keys.iter().find(|k| *k != "seed" && numeric(k))?.clone(),
        };
        if !numeric(&x) || rows.is_empty() {
            return None;
        }
        let metrics: Vec<String> = if spec.y.is_empty() {
            let goal: Vec<String> = self
                .columns
                .iter()
                .filter(|c| c.ends_with("goal_error_rad"))
                .cloned()
                .collect();
            if goal.is_empty() {
                ["rmse_x_rad", "rmse_y_rad"]
                    .iter()
                    .filter(|m| key_col(m).is_some())
                    .map(|m| m.to_string())
                    .collect()
            } else {
                goal
            }
        } else {
            spec.y.clone()
        };
        let xc = key_col(&x)?;
        let groups: Vec<usize> = keys
            .iter()
            .filter(|k| **k != x && *k != "seed")
            .filter_map(|k| key_col(k))
            .collect();
        let label = |r: &Vec<String>| {
            // A key the row's part does not sweep is left out of its label; a whole
            // table (e.g. a `controller`) is named by its `kind`.
            let parts: Vec<String> = groups
                .iter()
                .map(|&g| table_kind(&r[g]).unwrap_or_else(|| r[g].clone()))
                .filter(|c| !c.is_empty())
                .collect();
            if parts.is_empty() {
                "all".to_string()
            } else {
                parts.join(", ")
            }
        };
        // Each row's line, named once (a label parses the row's table cells).
        let row_labels: Vec<String> = rows.iter().map(|r| label(r)).collect();
        let mut labels: Vec<&String> = Vec::new();
        for l in &row_labels {
            if !labels.contains(&l) {
                labels.push(l);
            }
        }
        let panels = metrics
            .iter()
            .filter_map(|m| {
                let mc = key_col(m)?;
                let series = labels
                    .iter()
                    .enumerate()
                    .filter_map(|(i, l)| {
                        // Mean over the rows (seeds) at each x; a line whose rows lack
                        // the metric (another part's robot) is not drawn in its panel.
                        let mut points: Vec<(f64, f64, usize)> = Vec::new();
                        for (r, _) in rows
                            .iter()
                            .zip(&row_labels)
                            .filter(|(r, rl)| rl == l && !r[mc].is_empty() && !r[xc].is_empty())
                        {
                            let xv: f64 = r[xc].parse().unwrap_or(f64::NAN);
                            let yv: f64 = r[mc].parse().unwrap_or(f64::NAN);
                            match points.iter_mut().find(|p| p.0 == xv) {
                                Some(p) => {
                                    p.1 += yv;
                                    p.2 += 1;
                                }
                                None => points.push((xv, yv, 1)),
                            }
                        }
                        points.sort_by(|a, b| a.0.total_cmp(&b.0));
                        (!points.is_empty()).then(|| {
                            Series::new(
                                l,
                                i + 1,
                                points.iter().map(|p| (p.0, p.1 / p.2 as f64)).collect(),
                            )
                        })
                    })
                    .collect::<Vec<_>>();
                (!series.is_empty()).then(|| Panel {
                    title: format!("{m} against {x}"),
                    x_label: x.clone(),
                    y_label: m.clone(),
                    series,
                })
            })
            .collect::<Vec<_>>();
        (!panels.is_empty()).then(|| Figure {
            title: title.to_string(),
            columns: panels.len().min(2),
            panels,
        })
    }
}

/// The `kind` of a cell holding an inline table (`{ kind = "mrac-mpc", … }`).
fn table_kind(cell: &str) -> Option<String> {
    if !cell.starts_with('{') {
        return None;
    }
    let value: toml::Table = toml::from_str(&format!("v = {cell}")).ok()?;
    match value.get("v")?.get("kind")? {
        toml::Value::String(kind) => Some(kind.clone()),
        _ => None,
    }
}

/// Why a sweep file cannot be run.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The file cannot be read.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file is not a sweep.
    #[error("{file}: {message}")]
    Invalid {
        /// The file.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// The base scenario is wrong.
    #[error(transparent)]
    Base(#[from] ScenarioError),
}

/// A sweep read and expanded into its points.
#[derive(Clone, Debug)]
pub struct Sweep {
    /// The sweep file's settings.
    pub file: SweepFile,
    /// The swept keys, in the order of the grid, then the points' new keys (a sweep
    /// of parts: `sweep`, then each part's keys not named before).
    pub keys: Vec<String>,
    /// Every point.
    pub points: Vec<Point>,
}

impl Sweep {
    /// Reads the sweep at `path`.
    pub fn load(path: &Path) -> Result<Self, SweepError> {
        let text = std::fs::read_to_string(path).map_err(|source| SweepError::Io {
            file: path.display().to_string(),
            source,
        })?;
        let dir = path.parent().unwrap_or(Path::new(""));
        Self::parse(&text, &path.display().to_string(), dir)
    }

    /// Parses sweep text; a relative base resolves against `dir`.
    pub fn parse(text: &str, name: &str, dir: &Path) -> Result<Self, SweepError> {
        let invalid = |message: String| SweepError::Invalid {
            file: name.to_string(),
            message,
        };
        let file: SweepFile = toml::from_str(text).map_err(|e| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            invalid(match line {
                Some(l) => format!("line {l}: {}", e.message().trim()),
                None => e.message().trim().to_string(),
            })
        })?;
        if !file.parts.is_empty() {
            if file.base.is_some() || !file.grid.is_empty() || !file.points.is_empty() {
                return Err(invalid(
                    "parts: a sweep of parts has no base, grid or points of its own".into(),
                ));
            }
            return Self::of_parts(file, name, dir);
        }
        let Some(base) = &file.base else {
            return Err(invalid("base: missing (or give parts)".into()));
        };
        let base = {
            let p = PathBuf::from(base);
            let local = dir.join(&p);
            if p.is_relative() && local.exists() {
                local
            } else {
                p
            }
        };
        let mut keys: Vec<String> = file.grid.keys().cloned().collect();
        // The grid: every combination, the first key slowest.
        let mut points = vec![Point {
            base: base.clone(),
            part: None,
            overrides: Vec::new(),
        }];
        for (key, values) in &file.grid {
            let values = match values {
                toml::Value::Array(a) if !a.is_empty() => a.clone(),
                _ => {
                    return Err(invalid(format!(
                        "grid.{key}: must be a non-empty list of values"
                    )))
                }
            };
            points = points
                .into_iter()
                .flat_map(|p| {
                    values.iter().map(move |v| {
                        let mut o = p.overrides.clone();
                        o.push((key.clone(), v.clone()));
                        Point {
                            overrides: o,
                            ..p.clone()
                        }
                    })
                })
                .collect();
        }
        if file.grid.is_empty() {
            points.clear();
        }
        for table in &file.points {
            for k in table.keys() {
                if !keys.contains(k) {
                    keys.push(k.clone());
                }
            }
            points.push(Point {
                base: base.clone(),
                part: None,
                overrides: table.iter().map(|(k, v)| (k.clone(), v.clone())).collect(),
            });
        }
        if points.is_empty() {
            return Err(invalid("no points: give a [grid] or [[points]]".into()));
        }
        Ok(Sweep { file, keys, points })
    }

    /// A sweep of `file.parts`: each part loaded (relative to `dir`) and its points
    /// taken in order, tagged with the part's file stem.
    fn of_parts(file: SweepFile, name: &str, dir: &Path) -> Result<Self, SweepError> {
        let mut keys = vec!["sweep".to_string()];
        let mut points = Vec::new();
        for part in &file.parts {
            let path = dir.join(part);
            let sweep = Self::load(&path)?;
            if !sweep.file.parts.is_empty() {
                return Err(SweepError::Invalid {
                    file: name.to_string(),
                    message: format!("parts: {part} has parts of its own"),
                });
            }
            let stem = path
                .file_stem()
                .map_or_else(|| part.clone(), |s| s.to_string_lossy().into_owned());
            for k in sweep.keys {
                if !keys.contains(&k) {
                    keys.push(k);
                }
            }
            points.extend(sweep.points.into_iter().map(|p| Point {
                part: Some(stem.clone()),
                ..p
            }));
        }
        Ok(Sweep { file, keys, points })
    }

    /// The distinct base scenarios of the points, in their first point's order.
    pub fn bases(&self) -> Vec<&Path> {
        let mut bases: Vec<&Path> = Vec::new();
        for p in &self.points {
            if !bases.contains(&p.base.as_path()) {
                bases.push(&p.base);
            }
        }
        bases
    }

    /// The table cells of point `i`'s swept keys (a value as TOML, a string bare; empty
    /// for a key the point does not set).
    pub fn cells(&self, i: usize) -> Vec<String> {
        let p = &self.points[i];
        self.keys
            .iter()
            .map(|k| {
                if let (Some(part), "sweep") = (&p.part, k.as_str()) {
                    return part.clone();
                }
                p.overrides
                    .iter()
                    .find(|(pk, _)| pk == k)
                    .map(|(_, v)| match v {
                        toml::Value::String(s) => s.clone(),
                        other => other.to_string(),
                    })
                    .unwrap_or_default()
            })
            .collect()
    }

    /// Point `i`'s overrides as `key=value` text (the value as TOML), as `--set` takes
    /// them: what a worker elsewhere (a Ray task) needs to run the point.
    pub fn override_texts(&self, i: usize) -> Vec<String> {
        self.points[i]
            .overrides
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect()
    }

    /// Point `i` loaded on the base and checked (named `<base>-NNNN`): its scenario
    /// error, or one naming the file for a controller that does not fit.
    fn checked_point(&self, i: usize) -> Result<ScenarioFile, ScenarioError> {
        let sets: Vec<Override> = self.points[i]
            .overrides
            .iter()
            .map(|(k, v)| Override {
                key: k.clone(),
                value: v.clone(),
            })
            .collect();
        let mut f = ScenarioFile::load(&self.points[i].base, &sets)?;
        f.scenario.name = Some(format!("{}-{i:04}", f.name()));
        crate::check(&f).map_err(|e| match e {
            crate::RunError::Scenario(s) => s,
            other => ScenarioError::Invalid {
                file: f.file_name(),
                line: None,
                key: String::new(),
                message: other.to_string(),
            },
        })?;
        Ok(f)
    }

    /// Runs every point (logs into `out_dir` if the sweep logs) and returns the table.
    pub fn run(&self, out_dir: Option<&Path>, jobs: Option<usize>) -> Result<Table, SweepError> {
        self.run_with_progress(out_dir, jobs, &|_, _| {})
    }

    /// [`Self::run`], calling `progress(done, total)` as each point finishes (or fails
    /// its check), from whichever thread finished it.
    pub fn run_with_progress(
        &self,
        out_dir: Option<&Path>,
        jobs: Option<usize>,
        progress: &(dyn Fn(usize, usize) + Sync),
    ) -> Result<Table, SweepError> {
        // Each base must load on its own; a point's overrides may still break it.
        for base in self.bases() {
            ScenarioFile::load(base, &[])?;
        }
        let options = RunOptions {
            out_dir: out_dir.map(Path::to_path_buf),
            no_log: !self.file.log,
            live: None,
            keep_ticks: false,
        };
        let jobs = jobs
            .or(self.file.jobs)
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        // Each point is checked here, in order, and handed to the workers as soon as it
        // passes: a check that needs a θ₀ run (MRAC/MPC from another scenario's final
        // θ, run once per process) runs it while the workers run the points before it,
        // instead of holding every point back until it is done.
        let n = self.points.len();
        let outputs = crate::robots::run_fed(
            n,
            &options,
            jobs,
            &|_, _| {},
            &|done| progress(done, n),
            |send| {
                for i in 0..n {
                    let file = self.checked_point(i).map_err(crate::RunError::Scenario);
                    send(i, file.map(Cow::Owned));
                }
            },
        );
        let rows_metrics: Vec<Result<crate::Metrics, String>> = outputs
            .into_iter()
            .map(|r| r.map(|out| out.metrics).map_err(|e| e.to_string()))
            .collect();
        let mut metric_names: Vec<String> = Vec::new();
        for out in rows_metrics.iter().flatten() {
            for (k, _) in &out.0 {
                if !metric_names.contains(k) {
                    metric_names.push(k.clone());
                }
            }
        }
        let mut columns: Vec<String> = vec!["point".into()];
        columns.extend(self.keys.iter().cloned());
        columns.push("status".into());
        columns.extend(metric_names.iter().cloned());
        let number = |v: f64| {
            if v.is_nan() {
                String::new()
            } else {
                format!("{v:?}")
            }
        };
        let rows = self
            .points
            .iter()
            .zip(rows_metrics)
            .enumerate()
            .map(|(i, (_, r))| {
                let mut row = vec![i.to_string()];
                row.extend(self.cells(i));
                match r {
                    Ok(m) => {
                        row.push("ok".into());
                        for name in &metric_names {
                            row.push(m.get(name).map(number).unwrap_or_default());
                        }
                    }
                    Err(e) => {
                        row.push(e);
                        row.extend(metric_names.iter().map(|_| String::new()));
                    }
                }
                row
            })
            .collect();
        Ok(Table { columns, rows })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_summary_plot_averages_seeds_per_line_and_sorts_by_x() {
        let row = |x: &str, kind: &str, seed: &str, e: &str| {
            vec![
                "0".into(),
                x.into(),
                kind.into(),
                seed.into(),
                "ok".into(),
                e.into(),
            ]
        };
        let table = Table {
            columns: [
                "point",
                "plant.payload_lb",
                "controller.kind",
                "seed",
                "status",
                "goal_error_rad",
            ]
            .map(String::from)
            .to_vec(),
            rows: vec![
                row("1.0", "mpc", "1", "0.2"),
                row("0.0", "mpc", "1", "0.1"),
                row("1.0", "mpc", "2", "0.4"),
                row("0.0", "mrac-mpc", "1", "0.5"),
                vec![
                    "4".into(),
                    "2.0".into(),
                    "mpc".into(),
                    "1".into(),
                    "boom".into(),
                    String::new(),
                ],
            ],
        };
        let keys = ["plant.payload_lb", "controller.kind", "seed"].map(String::from);
        let f = table.figure(&keys, &PlotSpec::default(), "t").unwrap();
        assert_eq!(f.panels.len(), 1);
        let s = &f.panels[0].series;
        assert_eq!(
            (s[0].label.as_str(), s[1].label.as_str()),
            ("mpc", "mrac-mpc")
        );
        // Seeds 1 and 2 at 1 lb average to 0.3; the failed row is left out.
        assert_eq!(s[0].points, vec![(0.0, 0.1), (1.0, (0.2 + 0.4) / 2.0)]);
        assert_eq!(s[1].points, vec![(0.0, 0.5)]);
        // A sweep of parts: a row without the metric (another robot's) draws no line,
        // an empty key is left out of the label and a table is named by its kind.
        let mut parts = table.clone();
        parts.columns.insert(1, "sweep".into());
        parts.columns.push("link2.goal_error_rad".into());
        for r in &mut parts.rows {
            r.insert(1, "grub".into());
            r.push(String::new());
        }
        parts.rows.push(vec![
            "5".into(),
            "arm".into(),
            "1.0".into(),
            "{ kind = \"paper-nominal\" }".into(),
            "1".into(),
            "ok".into(),
            String::new(),
            "0.7".into(),
        ]);
        let keys = ["sweep", "plant.payload_lb", "controller.kind", "seed"].map(String::from);
        let f = parts.figure(&keys, &PlotSpec::default(), "t").unwrap();
        assert_eq!(f.panels.len(), 2);
        let labels = |p: &Panel| p.series.iter().map(|s| s.label.clone()).collect::<Vec<_>>();
        assert_eq!(labels(&f.panels[0]), ["grub, mpc", "grub, mrac-mpc"]);
        assert_eq!(labels(&f.panels[1]), ["arm, paper-nominal"]);
        assert_eq!(f.panels[1].series[0].points, vec![(1.0, 0.7)]);
        // No numeric key but the seed: no plot.
        let keys = ["controller.kind", "seed"].map(String::from);
        assert!(table.figure(&keys, &PlotSpec::default(), "t").is_none());
    }

    #[test]
    fn a_grid_expands_to_every_combination_and_points_add_rows() {
        let s = Sweep::parse(
            r#"
base = "grub/default"
[grid]
"plant.payload_lb" = [0.0, 1.0, 3.0]
seed = [1, 2]
[[points]]
"controller.kind" = "pid"
"#,
            "<sweep>",
            Path::new(""),
        )
        .unwrap();
        assert_eq!(s.points.len(), 7);
        assert_eq!(s.keys, ["plant.payload_lb", "seed", "controller.kind"]);
        assert_eq!(
            s.points[3].overrides,
            [
                ("plant.payload_lb".to_string(), toml::Value::Float(1.0)),
                ("seed".to_string(), toml::Value::Integer(2))
            ]
        );
        assert!(Sweep::parse("base = \"x\"", "<s>", Path::new("")).is_err());
        let e = Sweep::parse("base = \"x\"\n[grid]\nseed = 3", "<s>", Path::new("")).unwrap_err();
        assert!(e.to_string().contains("grid.seed"), "{e}");
    }

    #[test]
    fn a_bad_point_fails_its_row_only_and_the_table_is_csv() {
        let s = Sweep::parse(
            r#"
base = "grub/default"
[grid]
"plant.payload_lb" = [3.0, -1.0]
"duration_s" = [2.0]
"#,
            "<sweep>",
            Path::new(""),
        )
        .unwrap();
        let calls = std::sync::Mutex::new(Vec::new());
        let t = s
            .run_with_progress(None, Some(2), &|done, total| {
                calls.lock().unwrap().push((done, total))
            })
            .unwrap();
        // Every point reported once, the failed one too, counting up to the total.
        let mut calls = calls.into_inner().unwrap();
        calls.sort();
        assert_eq!(calls, [(1, 2), (2, 2)]);
        assert_eq!(t.rows.len(), 2);
        let status = t.columns.iter().position(|c| c == "status").unwrap();
        assert_eq!(t.rows[0][status], "ok");
        assert!(
            t.rows[1][status].contains("plant.payload_lb"),
            "{:?}",
            t.rows[1]
        );
        let goal = t.column("goal_error_rad").unwrap();
        assert!(goal[0].is_finite() && goal[1].is_nan());
        let csv = t.csv();
        assert!(
            csv.starts_with("point,plant.payload_lb,duration_s,status,"),
            "{csv}"
        );
        assert_eq!(csv.lines().count(), 3);
    }

    #[test]
    fn a_sweep_of_parts_runs_each_on_its_base_in_one_table() {
        let dir = std::env::temp_dir().join(format!("softctl-parts-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let write = |name: &str, text: &str| std::fs::write(dir.join(name), text).unwrap();
        write(
            "a.toml",
            "base = \"grub/default\"\nduration_s = 0\n[grid]\nduration_s = [1.0, 2.0]\n",
        );
        write(
            "b.toml",
            "base = \"grub/default\"\n[grid]\n\"plant.payload_lb\" = [1.0]\nseed = [3]\n",
        );
        write("both.toml", "parts = [\"a.toml\", \"b.toml\"]\n");
        write("nested.toml", "parts = [\"both.toml\"]\n");
        write(
            "mixed.toml",
            "base = \"grub/default\"\nparts = [\"a.toml\"]\n",
        );
        // `a.toml` has an unknown key: the error names the part's file and line.
        let e = Sweep::load(&dir.join("both.toml")).unwrap_err().to_string();
        assert!(e.contains("a.toml") && e.contains("line 2"), "{e}");
        write(
            "a.toml",
            "base = \"grub/default\"\n[grid]\nduration_s = [1.0, 2.0]\n",
        );
        let s = Sweep::load(&dir.join("both.toml")).unwrap();
        assert_eq!(s.keys, ["sweep", "duration_s", "plant.payload_lb", "seed"]);
        assert_eq!(s.points.len(), 3);
        assert_eq!(s.cells(0), ["a", "1.0", "", ""]);
        assert_eq!(s.cells(2), ["b", "", "1.0", "3"]);
        assert_eq!(s.bases(), [Path::new("grub/default")]);
        let t = s.run(None, Some(2)).unwrap();
        assert_eq!(
            &t.columns[..6],
            [
                "point",
                "sweep",
                "duration_s",
                "plant.payload_lb",
                "seed",
                "status"
            ]
        );
        assert!(t.rows.iter().all(|r| r[5] == "ok"), "{:?}", t.rows);
        // The same points as each part run alone, row for row.
        let alone = Sweep::load(&dir.join("b.toml"))
            .unwrap()
            .run(None, Some(1))
            .unwrap();
        assert_eq!(t.rows[2][6..], alone.rows[0][4..]);
        for bad in ["nested.toml", "mixed.toml"] {
            let e = Sweep::load(&dir.join(bad)).unwrap_err().to_string();
            assert!(e.contains(bad) && e.contains("parts"), "{e}");
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
