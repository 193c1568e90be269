//! Figures of runs: the panels `softctl review --plot` and `softctl reproduce` draw from
//! what the runs logged (a run in memory or read back from its log).

use crate::engine::{CONTROLLER, INPUT, MEASUREMENT, REFERENCE, STATE};
use crate::plot::{Figure, Panel, Series};
use crate::robots::RunOutput;
use crate::scenario::RobotKind;

const DEG: f64 = 180.0 / std::f64::consts::PI;
const PSI: f64 = 1.0 / softctl_plant::units::PA_PER_PSI;

/// `(t, field · scale)` of a run's topic, thinned to about 1500 points (empty when the
/// topic lacks the field).
pub fn trace(out: &RunOutput, topic: usize, field: &str, scale: f64) -> Vec<(f64, f64)> {
    let Some(values) = out.memory.column(topic, field) else {
        return Vec::new();
    };
    let every = (out.memory.len() / 1500).max(1);
    out.memory
        .t()
        .iter()
        .zip(values)
        .step_by(every)
        .map(|(t, v)| (*t, v * scale))
        .collect()
}

/// One panel: the first run's reference as "goal", then each run's value.
pub fn panel(
    title: &str,
    y_label: &str,
    lines: &[(&RunOutput, &str)],
    reference: (usize, &str),
    value: (usize, &str),
    scale: f64,
) -> Panel {
    let mut series = Vec::new();
    if let Some((first, _)) = lines.first() {
        series.push(Series::new(
            "goal",
            0,
            trace(first, reference.0, reference.1, scale),
        ));
    }
    for (i, (out, label)) in lines.iter().enumerate() {
        series.push(Series::new(
            label,
            i + 1,
            trace(out, value.0, value.1, scale),
        ));
    }
    Panel {
        title: title.into(),
        x_label: "t (s)".into(),
        y_label: y_label.into(),
        series,
    }
}

/// One panel of each run's tracking error `reference − value`.
pub fn error_panel(
    title: &str,
    y_label: &str,
    lines: &[(&RunOutput, &str)],
    reference: (usize, &str),
    value: (usize, &str),
) -> Panel {
    let series = lines
        .iter()
        .enumerate()
        .map(|(i, (out, label))| {
            let r = trace(out, reference.0, reference.1, 1.0);
            let y = trace(out, value.0, value.1, 1.0);
            let e = r.iter().zip(&y).map(|(a, b)| (a.0, a.1 - b.1)).collect();
            Series::new(label, i + 1, e)
        })
        .collect();
    Panel {
        title: title.into(),
        x_label: "t (s)".into(),
        y_label: y_label.into(),
        series,
    }
}

/// Panel of the named fields of several runs: one line per run and field.
fn fields_panel(
    title: &str,
    y_label: &str,
    runs: &[(&RunOutput, &str)],
    fields: &[(usize, &str, &str)],
    scale: f64,
) -> Panel {
    let mut series = Vec::new();
    for (out, name) in runs {
        for (topic, field, what) in fields {
            let points = trace(out, *topic, field, scale);
            if !points.is_empty() {
                let label = if runs.len() > 1 {
                    format!("{name}: {what}")
                } else {
                    (*what).to_string()
                };
                series.push(Series::new(&label, series.len() + 1, points));
            }
        }
    }
    Panel {
        title: title.into(),
        x_label: "t (s)".into(),
        y_label: y_label.into(),
        series,
    }
}

/// Whether any run's MRAC Ω field is ever non-zero.
fn has_mrac(runs: &[(&RunOutput, &str)], field: &str) -> bool {
    runs.iter().any(|(out, _)| {
        out.memory
            .column(CONTROLLER, field)
            .is_some_and(|v| v.iter().any(|x| *x != 0.0 && x.is_finite()))
    })
}

/// Per joint or axis: the goal, each run's angle and the reference its controller
/// tracked, the inputs, and MRAC's Ω where a run has MRAC. Every run must be of the
/// same robot.
pub fn runs_figure(runs: &[(&RunOutput, &str)]) -> Result<Figure, String> {
    let Some((first, _)) = runs.first() else {
        return Err("no runs to plot".into());
    };
    let robot = first.robot;
    if let Some((other, name)) = runs.iter().find(|(o, _)| o.robot != robot) {
        return Err(format!(
            "{name} is a {} run, the first a {} run: overlay runs of one robot",
            other.robot.name(),
            robot.name()
        ));
    }
    let names: Vec<&str> = runs.iter().map(|(_, n)| *n).collect();
    let angle = |title: &str, y: &str, goal: &str, q: (usize, &str), q_ref: Option<&str>| {
        let mut p = panel(title, y, runs, (REFERENCE, goal), q, DEG);
        if let Some(f) = q_ref {
            for (i, (out, name)) in runs.iter().enumerate() {
                let points = trace(out, CONTROLLER, f, DEG);
                if !points.is_empty() {
                    p.series.push(Series::new(
                        &format!("{name}: q_ref"),
                        runs.len() + 1 + i,
                        points,
                    ));
                }
            }
        }
        p
    };
    let mut panels = Vec::new();
    match robot {
        RobotKind::Grub => {
            panels.push(angle(
                "joint angle",
                "q (°)",
                "q_goal_rad",
                (STATE, "q_rad"),
                Some("q_ref_rad"),
            ));
            panels.push(fields_panel(
                "chamber pressure commands",
                "p (psi)",
                runs,
                &[
                    (INPUT, "p_plus_des_pa", "p⁺"),
                    (INPUT, "p_minus_des_pa", "p⁻"),
                ],
                PSI,
            ));
            if has_mrac(runs, "omega_rad_s2") {
                panels.push(fields_panel(
                    "MRAC",
                    "Ω (rad/s²)",
                    runs,
                    &[(CONTROLLER, "omega_rad_s2", "Ω")],
                    1.0,
                ));
            }
        }
        RobotKind::KingLouie => {
            for link in 2..=4 {
                panels.push(angle(
                    &format!("link {link}"),
                    &format!("q{link} (°)"),
                    &format!("q_goal{link}_rad"),
                    (STATE, &format!("q{link}_rad")),
                    Some(&format!("q_ref{link}_rad")),
                ));
            }
            let omega = has_mrac(runs, "omega2_rad_s2");
            if omega {
                panels.push(fields_panel(
                    "MRAC",
                    "Ω (rad/s²)",
                    runs,
                    &[
                        (CONTROLLER, "omega2_rad_s2", "link 2"),
                        (CONTROLLER, "omega3_rad_s2", "link 3"),
                        (CONTROLLER, "omega4_rad_s2", "link 4"),
                    ],
                    1.0,
                ));
            }
            let inputs: Vec<(usize, String, String)> = (2..=4)
                .flat_map(|l| {
                    [
                        (INPUT, format!("p_plus_des{l}_pa"), format!("p⁺ {l}")),
                        (INPUT, format!("p_minus_des{l}_pa"), format!("p⁻ {l}")),
                    ]
                })
                .collect();
            let inputs: Vec<(usize, &str, &str)> = inputs
                .iter()
                .map(|(t, f, w)| (*t, f.as_str(), w.as_str()))
                .collect();
            panels.push(fields_panel(
                &format!("pressure commands ({})", names[0]),
                "p (psi)",
                &runs[..1],
                &inputs,
                PSI,
            ));
        }
        RobotKind::Carr => {
            for axis in ["x", "y"] {
                let field = format!("theta_{axis}_rad");
                panels.push(panel(
                    &format!("footplate angle about {axis}"),
                    &format!("theta_{axis} (rad)"),
                    runs,
                    (REFERENCE, &field),
                    (MEASUREMENT, &field),
                    1.0,
                ));
            }
            panels.push(fields_panel(
                &format!("regulator commands ({})", names[0]),
                "U (V)",
                &runs[..1],
                &[
                    (INPUT, "v1_v", "muscle 1"),
                    (INPUT, "v2_v", "muscle 2"),
                    (INPUT, "v3_v", "muscle 3"),
                    (INPUT, "v4_v", "muscle 4"),
                ],
                1.0,
            ));
        }
    }
    Ok(Figure {
        title: names.join(" vs "),
        columns: 2,
        panels,
    })
}
