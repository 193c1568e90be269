//! The `softctl` binary as a user meets it: a wrong scenario exits 2 with one message
//! naming the file, the line and the key, never a panic; a runtime failure exits 1;
//! good input does its job.

use std::path::{Path, PathBuf};
use std::process::Command;

fn softctl(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_softctl"))
        .args(args)
        .output()
        .expect("the binary runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A fresh folder for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("softctl-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

const GOOD: &str = r#"robot = "grub"
seed = 3

[plant]
payload_kg = 1.0

[controller]
kind = "mpc"

[controller.mpc]
horizon = 20

[reference]
kind = "steps"
goals_deg = [0, 10]
hold_s = 2.0
"#;

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

#[test]
fn every_bad_input_exits_two_naming_the_file_the_line_and_the_key() {
    let dir = scratch("corpus");
    // (what is wrong, the file's text, words the message must hold, line)
    let cases: Vec<(&str, String, &str, Option<usize>)> = vec![
        (
            "malformed TOML",
            GOOD.replace("seed = 3", "seed = = 3"),
            "",
            Some(2),
        ),
        (
            "unknown key",
            GOOD.replace("hold_s = 2.0", "hold_s = 2.0\nholdd = 1"),
            "reference.holdd",
            Some(17),
        ),
        (
            "wrong type",
            GOOD.replace("seed = 3", "seed = \"three\""),
            "seed",
            Some(2),
        ),
        (
            "negative mass",
            GOOD.replace("payload_kg = 1.0", "payload_kg = -1.0"),
            "plant.payload_kg",
            Some(5),
        ),
        (
            "zero time step",
            GOOD.replace("seed = 3", "seed = 3\n[rates]\ncontrol_dt_s = 0.0"),
            "rates.control_dt_s",
            Some(4),
        ),
        (
            "horizon of 0",
            GOOD.replace("horizon = 20", "horizon = 0"),
            "controller.mpc.horizon",
            Some(11),
        ),
        (
            "an iteration budget of 0",
            GOOD.replace("horizon = 20", "horizon = 20\nmax_iter = 0"),
            "controller.mpc.max_iter",
            Some(12),
        ),
        (
            "event after the end",
            GOOD.replace(
                "seed = 3",
                "seed = 3\n[[events]]\nt_s = 99.0\npayload_kg = 0.0",
            ),
            "events[0].t_s",
            Some(4),
        ),
        (
            "controller that does not fit the robot",
            GOOD.replace("kind = \"mpc\"", "kind = \"mpc-dual\""),
            "controller.kind",
            Some(8),
        ),
        (
            "missing section",
            GOOD.replace("[reference]", "[nothing]"),
            "",
            None,
        ),
        (
            "a reference model that never moves",
            GOOD.replace(
                "kind = \"mpc\"",
                "kind = \"mrac-mpc\"\n[controller.mrac]\nalpha_per_s = 0.0",
            )
            .replace("[controller.mpc]\nhorizon = 20\n", ""),
            "controller.mrac.alpha_per_s",
            Some(10),
        ),
        (
            "an absurd RLS guess",
            GOOD.replace(
                "kind = \"mpc\"",
                "kind = \"mpc\"\n[controller.rls]\ninitial_inertia_kg_m2 = 1e-12",
            ),
            "controller.rls.initial_inertia_kg_m2",
            Some(10),
        ),
        (
            "a sensor rate nothing reads",
            GOOD.replace("seed = 3", "seed = 3\n[rates]\nsensor_dt_s = 0.01"),
            "rates.sensor_dt_s",
            Some(4),
        ),
        (
            "a sensor rate that does not divide the control rate",
            GOOD.replace("seed = 3", "seed = 3\n[rates]\nsensor_dt_s = 0.03")
                .replace(
                    "kind = \"mpc\"",
                    "kind = \"mpc\"\n[controller.rls]\ninitial_inertia_kg_m2 = 0.01",
                ),
            "rates.sensor_dt_s",
            Some(4),
        ),
        (
            "the gains given two ways",
            GOOD.replace(
                "kind = \"mpc\"",
                "kind = \"mrac-mpc\"\n[controller.mrac]\ngamma = 1e-3\nadaptation_time_s = 4.0",
            )
            .replace("[controller.mpc]\nhorizon = 20\n", ""),
            "controller.mrac.adaptation_time_s",
            Some(11),
        ),
        (
            "goals outside the joint range",
            GOOD.replace("[0, 10]", "[0, 500]"),
            "reference.goals_deg[1]",
            Some(15),
        ),
    ];
    for (what, text, key, line) in cases {
        let path = write(&dir, "bad.toml", &text);
        for command in ["run", "check"] {
            let (code, out, err) =
                softctl(&[command, &path, "--no-log"][..if command == "run" { 3 } else { 2 }]);
            assert_eq!(code, 2, "{what} ({command}): {err}{out}");
            assert!(!err.contains("panicked"), "{what}: {err}");
            assert_eq!(err.lines().count(), 1, "{what}: one message: {err}");
            let at = match line {
                Some(l) => format!("{path}:{l}:"),
                None => format!("{path}:"),
            };
            assert!(
                err.contains(&at),
                "{what} ({command}): expected {at} in {err}"
            );
            assert!(
                err.contains(key),
                "{what} ({command}): expected {key} in {err}"
            );
        }
    }
    // A missing file is named.
    let (code, _, err) = softctl(&["run", "/nonexistent/softctl.toml"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("/nonexistent/softctl.toml"), "{err}");
    // A --set that breaks a key is reported as set on the command line.
    let good = write(&dir, "good.toml", GOOD);
    let (code, _, err) = softctl(&["check", &good, "--set", "plant.payload_kg=-3"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("plant.payload_kg") && err.contains("--set"),
        "{err}"
    );
    let (code, _, err) = softctl(&["check", &good, "--set", "novalue"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("key.path=value"), "{err}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_good_scenario_runs_and_reports_its_metrics_as_json() {
    let dir = scratch("good");
    let good = write(&dir, "good.toml", GOOD);
    let light = write(
        &dir,
        "light.toml",
        &GOOD.replace("payload_kg = 1.0", "payload_kg = 0.2"),
    );
    let (code, out, err) = softctl(&[
        "run",
        &good,
        &light,
        "-o",
        &dir.display().to_string(),
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let lines: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0]["name"], "good");
    assert_eq!(lines[1]["name"], "light");
    // 4 s at 20 Hz; two steps; the log is where -o says.
    assert_eq!(lines[0]["ticks"], 80);
    assert_eq!(lines[0]["metrics"]["steps"], 2.0);
    assert!(lines[0]["metrics"]["goal_error_rad"].as_f64().unwrap() < 0.02);
    let log = lines[0]["log"].as_str().unwrap();
    assert_eq!(Path::new(log), dir.join("good.mcap"));
    let state = softctl_cli::log::read_topic(log, "/grub/state").unwrap();
    assert_eq!(state.len(), 80);
    assert_eq!(state[40].1["payload_kg"], 1.0);
    // The same seed gives the same numbers; another seed other noise.
    let (_, again, _) = softctl(&["run", &good, "--no-log", "--json"]);
    let again: serde_json::Value = serde_json::from_str(again.trim()).unwrap();
    assert_eq!(again["metrics"], lines[0]["metrics"]);
    let (_, other, _) = softctl(&["run", &good, "--no-log", "--json", "--seed", "4"]);
    let other: serde_json::Value = serde_json::from_str(other.trim()).unwrap();
    assert_ne!(
        other["metrics"]["rms_error_rad"],
        lines[0]["metrics"]["rms_error_rad"]
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn an_unwritable_log_path_is_named_and_exits_one() {
    let (code, _, err) = softctl(&[
        "run",
        "grub/default",
        "--out",
        "/proc/softctl-no-such-dir/run.mcap",
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("/proc/softctl-no-such-dir/run.mcap"), "{err}");
}

#[test]
fn shipped_scenarios_are_listed_and_checked_by_name() {
    let (code, out, err) = softctl(&["scenarios"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.lines().any(|l| l.starts_with("grub/default ")), "{out}");
    assert!(
        out.lines()
            .any(|l| l.starts_with("king_louie/pick_place_nominal ")),
        "{out}"
    );
    let (code, out, err) = softctl(&["check", "grub/default", "carr/x_axis_mpc_single"]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(out.lines().count(), 2, "{out}");
}

#[test]
fn unknown_arguments_are_usage_errors() {
    let (code, _, err) = softctl(&["run", "--no-such-flag"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--no-such-flag"));
}

#[test]
fn urdf_prints_the_arm_and_rejects_a_bad_payload() {
    let (code, out, err) = softctl(&["urdf", "--payload-lb", "3"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.starts_with("<?xml"));
    assert_eq!(out.matches("type=\"revolute\"").count(), 4);
    for bad in ["-2", "nan", "1e308"] {
        let (code, _, err) = softctl(&["urdf", "--payload-lb", bad]);
        assert_eq!(code, 2, "{bad}: {err}");
        assert!(err.contains("--payload-lb"), "{err}");
    }
}

#[test]
fn a_full_disk_is_an_error_not_a_panic() {
    if !Path::new("/dev/full").exists() {
        return;
    }
    let (code, _, err) = softctl(&["run", "grub/default", "--out", "/dev/full"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn a_rejected_run_leaves_an_existing_log_as_it_was() {
    let dir = scratch("keep");
    let log = dir.join("keep.mcap").display().to_string();
    let (code, _, err) = softctl(&[
        "run",
        "grub/default",
        "--out",
        &log,
        "--set",
        "duration_s=2",
    ]);
    assert_eq!(code, 0, "{err}");
    let before = std::fs::read(&log).unwrap();
    let (code, _, err) = softctl(&[
        "run",
        "grub/default",
        "--out",
        &log,
        "--set",
        "plant.payload_lb=nan",
    ]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(std::fs::read(&log).unwrap(), before, "the log was touched");
    // A finished run leaves only its log, no temporary file.
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["keep.mcap"]);
    std::fs::remove_dir_all(dir).unwrap();
}

/// Starts a 300 s King Louie run logging into `dir`, signals it with `signal` after
/// 0.8 s and returns its exit code.
fn interrupted_run(dir: &Path, signal: &str) -> i32 {
    let mut child = Command::new(env!("CARGO_BIN_EXE_softctl"))
        .args(["run", "king_louie/pick_place_nominal", "-o"])
        .arg(dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(800));
    let _ = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status();
    child.wait().unwrap().code().unwrap_or(-1)
}

#[test]
fn ctrl_c_ends_a_run_with_a_complete_indexed_log() {
    let dir = scratch("sigint");
    let code = interrupted_run(&dir, "-INT");
    let log = dir.join("pick_place_nominal.mcap");
    let bytes = std::fs::read(&log).unwrap();
    // Complete: the summary (with its chunk index) is there and every message reads.
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("an indexed file");
    let stats = summary.stats.expect("statistics");
    let state = softctl_cli::log::read_topic(&log, "/king_louie/state").unwrap();
    // Five topics of numbers and the 3D frames, one message each per tick; the scene
    // at the start; one `/events` and one `/scene` message per payload change (the
    // attach at 90 s, the removal at 210 s).
    let per_tick = 6 * state.len() as u64;
    assert!(
        (per_tick + 1..=per_tick + 5).contains(&stats.message_count),
        "{} messages for {} ticks",
        stats.message_count,
        state.len()
    );
    if code == 130 {
        assert!(state.len() < 30_000, "stopped early: {}", state.len());
    } else {
        assert_eq!(
            (code, state.len()),
            (0, 30_000),
            "ran to its end before the signal"
        );
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_killed_run_leaves_its_log_readable_up_to_the_last_closed_chunk() {
    let dir = scratch("sigkill");
    let code = interrupted_run(&dir, "-KILL");
    if code == 0 {
        return; // finished before the signal: nothing was cut
    }
    let bytes = std::fs::read(dir.join("pick_place_nominal.mcap.part")).unwrap();
    let mut read = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        match m {
            Ok(_) => read += 1,
            Err(_) => break,
        }
    }
    // Chunks close once per simulated second: at least a second of every topic.
    assert!(read >= 5 * 100, "only {read} messages recovered");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_limit_cycle_is_flagged_in_the_metrics_and_the_output() {
    // Paper A's Grub model (I = 0.1 kg·m², 3 lb) on a 1 lb truth that is otherwise
    // the model limit-cycles at ±32° under nominal MPC; with the 3 lb it was built for,
    // it settles.
    let same = [
        "--set",
        "plant.stiffness_scale=1",
        "--set",
        "plant.torque_gain_scale=1",
        "--set",
        "plant.friction_nm=0",
    ];
    let (code, out, err) = softctl(
        &[
            &[
                "run",
                "grub/table1_nominal",
                "--no-log",
                "--set",
                "plant.payload_lb=1",
            ][..],
            &same,
        ]
        .concat(),
    );
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("warning: sustained oscillation"), "{out}");
    let (_, json, _) = softctl(
        &[
            &[
                "run",
                "grub/table1_nominal",
                "--no-log",
                "--json",
                "--set",
                "plant.payload_lb=1",
            ][..],
            &same,
        ]
        .concat(),
    );
    let m: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
    assert_eq!(m["metrics"]["oscillating"], 1.0);
    assert!(m["metrics"]["oscillation_rad"].as_f64().unwrap() > 20f64.to_radians());
    let (_, json, _) = softctl(&["run", "grub/table1_nominal", "--no-log", "--json"]);
    let m: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
    assert_eq!(m["metrics"]["oscillating"], 0.0);
}

#[test]
fn review_recomputes_the_runs_metrics_from_their_logs() {
    let dir = scratch("review");
    let d = dir.display().to_string();
    let names = [
        "grub/rls",
        "king_louie/steps_nominal_3lb",
        "carr/x_axis_ilc",
    ];
    let mut args = vec!["run", "-o", &d, "--json", "--set", "duration_s=30"];
    args.extend(names);
    let (code, runs, err) = softctl(&args);
    assert_eq!(code, 0, "{err}");
    let logs: Vec<String> = ["rls", "steps_nominal_3lb", "x_axis_ilc"]
        .iter()
        .map(|n| dir.join(format!("{n}.mcap")).display().to_string())
        .collect();
    let mut review_args = vec!["review", "--json"];
    review_args.extend(logs.iter().map(String::as_str));
    let (code, reviews, err) = softctl(&review_args);
    assert_eq!(code, 0, "{err}");
    for (run, review) in runs.lines().zip(reviews.lines()) {
        let run: serde_json::Value = serde_json::from_str(run).unwrap();
        let review: serde_json::Value = serde_json::from_str(review).unwrap();
        assert_eq!(review["damage"], serde_json::Value::Null);
        let (rm, vm) = (
            run["metrics"].as_object().unwrap(),
            review["metrics"].as_object().unwrap(),
        );
        // Every tracking metric, to the bit (the identification's fit is not in a log).
        assert!(vm.len() >= 5, "{vm:?}");
        for (k, v) in vm {
            assert_eq!(rm.get(k), Some(v), "{}: {k}", run["name"]);
        }
    }
    // A log cut short is reviewed up to the damage; a file that is not MCAP exits 2.
    let bytes = std::fs::read(&logs[1]).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let (code, out, err) = softctl(&["review", &cut.display().to_string()]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("damaged"), "{out}");
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"not a log").unwrap();
    let (code, _, err) = softctl(&["review", &junk.display().to_string()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("MCAP"), "{err}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn reproduce_sets_each_run_beside_the_paper_and_writes_its_report() {
    let dir = scratch("reproduce");
    let d = dir.display().to_string();
    let (code, out, err) = softctl(&["reproduce", "table1", "-o", &d, "--json"]);
    assert_eq!(code, 0, "{err}");
    let r: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    let rows = &r["sections"][0]["rows"];
    // Table I as transcribed, and the simulated values are those of `softctl run`.
    assert_eq!(rows[0]["paper"], serde_json::json!([17.22, 2.94, 6.29]));
    assert_eq!(rows[1]["paper"], serde_json::json!([15.90, 2.10, 5.97]));
    let (code, run, err) = softctl(&["run", "grub/table1_mrac_mpc", "--no-log", "--json"]);
    assert_eq!(code, 0, "{err}");
    let run: serde_json::Value = serde_json::from_str(run.trim()).unwrap();
    let rms_deg = run["metrics"]["rms_error_rad"]
        .as_f64()
        .unwrap()
        .to_degrees();
    let ours = rows[1]["ours"][0].as_f64().unwrap();
    assert!((ours - rms_deg).abs() < 1e-9, "{ours} vs {rms_deg}");
    // The finding is stated with its numbers; the report and both logs are written.
    let c2 = &r["findings"][0];
    assert_eq!(c2["id"], "C2");
    assert!(c2["detail"]
        .as_str()
        .unwrap()
        .contains(&format!("{ours:.2}°")));
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(
        report.contains("[17.22]") && report.contains("**C2 — "),
        "{report}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(json, r);
    for log in ["grub_table1_nominal.mcap", "grub_table1_mrac_mpc.mcap"] {
        assert!(dir.join(log).is_file(), "{log}");
    }
    // Table I's plot, linked from the report.
    let png = std::fs::read(dir.join("paper_a.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert!(report.contains("](paper_a.png)"), "{report}");
    // A part that does not exist is a usage error.
    let (code, _, err) = softctl(&["reproduce", "table9", "-o", &d]);
    assert_eq!(code, 2);
    assert!(err.contains("`table9` is not a part"), "{err}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_model_inertia_from_an_rls_run_is_that_runs_estimate() {
    let dir = scratch("inertia-from");
    let rls = write(
        &dir,
        "rls.toml",
        &GOOD.replace(
            "[controller.mpc]",
            "[controller.rls]\ninitial_inertia_kg_m2 = 0.01\n\n[controller.mpc]",
        ),
    );
    let from = write(
        &dir,
        "from.toml",
        &GOOD.replace(
            "[controller]",
            "[model]\ninertia_from = \"rls.toml\"\n\n[controller]",
        ),
    );
    let (code, out, err) = softctl(&["run", &rls, "--no-log", "--json"]);
    assert_eq!(code, 0, "{err}");
    let estimate = serde_json::from_str::<serde_json::Value>(out.trim()).unwrap()["metrics"]
        ["inertia_estimate_kg_m2"]
        .as_f64()
        .unwrap();
    // The same run with the model's inertia given as that number: the same metrics.
    let given = write(
        &dir,
        "given.toml",
        &GOOD.replace(
            "[controller]",
            &format!("[model]\ninertia_kg_m2 = {estimate:?}\n\n[controller]"),
        ),
    );
    let (c1, a, e1) = softctl(&["run", &from, "--no-log", "--json"]);
    let (c2, b, e2) = softctl(&["run", &given, "--no-log", "--json"]);
    assert_eq!((c1, c2), (0, 0), "{e1}{e2}");
    let (a, b): (serde_json::Value, serde_json::Value) = (
        serde_json::from_str(a.trim()).unwrap(),
        serde_json::from_str(b.trim()).unwrap(),
    );
    assert_eq!(a["metrics"], b["metrics"]);
    // A run without an estimate, and two ways at once, are named errors.
    let none = write(
        &dir,
        "none.toml",
        &GOOD.replace(
            "[controller]",
            "[model]\ninertia_from = \"given.toml\"\n\n[controller]",
        ),
    );
    let (code, _, err) = softctl(&["run", &none, "--no-log"]);
    assert_eq!(code, 2);
    assert!(
        err.contains("model.inertia_from") && err.contains("no RLS estimate"),
        "{err}"
    );
    let both = write(
        &dir,
        "both.toml",
        &GOOD.replace(
            "[controller]",
            "[model]\ninertia_from = \"rls.toml\"\ninertia_kg_m2 = 0.1\n\n[controller]",
        ),
    );
    let (code, _, err) = softctl(&["run", &both, "--no-log"]);
    assert_eq!(code, 2);
    assert!(err.contains("one way"), "{err}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn review_plots_logs_of_one_robot_overlaid_and_refuses_to_mix_robots() {
    let dir = scratch("review-plot");
    let d = dir.display().to_string();
    let good = write(&dir, "good.toml", GOOD);
    let light = write(
        &dir,
        "light.toml",
        &GOOD.replace("payload_kg = 1.0", "payload_kg = 0.2"),
    );
    let (code, _, err) = softctl(&["run", &good, &light, "-o", &d]);
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = softctl(&[
        "run",
        "king_louie/steps_nominal_0lb",
        "--set",
        "duration_s=1.0",
        "-o",
        &d,
    ]);
    assert_eq!(code, 0, "{err}");
    let logs = ["good.mcap", "light.mcap"].map(|l| dir.join(l).display().to_string());
    let png = dir.join("both.png").display().to_string();
    let (code, out, err) = softctl(&["review", &logs[0], &logs[1], "--plot", &png]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("plot: "), "{out}");
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let arm = dir.join("steps_nominal_0lb.mcap").display().to_string();
    let (code, _, err) = softctl(&["review", &logs[0], &arm, "--plot", &png]);
    assert_eq!(code, 2);
    assert!(err.contains("overlay runs of one robot"), "{err}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_output_folder_removed_during_a_run_is_an_error_naming_the_log() {
    let dir = scratch("removed");
    let out = dir.join("logs");
    let child = Command::new(env!("CARGO_BIN_EXE_softctl"))
        .args(["run", "king_louie/pick_place_nominal", "-o"])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Once the log is being written, the folder goes.
    let part = out.join("pick_place_nominal.mcap.part");
    let start = std::time::Instant::now();
    while !part.exists() && start.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert!(part.exists(), "the run never started its log");
    std::fs::remove_dir_all(&out).unwrap();
    let done = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&done.stderr);
    assert_eq!(done.status.code(), Some(1), "{err}");
    assert!(
        err.contains("pick_place_nominal.mcap") && !err.contains("panicked"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_sweep_gives_the_same_table_on_one_and_on_two_threads_and_plots_it() {
    let dir = scratch("sweep-jobs");
    let sweep = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../sweeps/grub_payload.toml"
    );
    let mut tables = Vec::new();
    for jobs in ["1", "2"] {
        let out = dir.join(jobs);
        let (code, stdout, err) = softctl(&[
            "sweep",
            sweep,
            "--jobs",
            jobs,
            "-o",
            &out.display().to_string(),
        ]);
        assert_eq!(code, 0, "{err}");
        assert!(stdout.contains("plot: "), "{stdout}");
        let png = std::fs::read(out.join("grub_payload.png")).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        tables.push(std::fs::read_to_string(out.join("grub_payload.csv")).unwrap());
    }
    assert_eq!(tables[0], tables[1]);
    assert_eq!(tables[0].lines().count(), 27, "a header and 26 points");
    std::fs::remove_dir_all(dir).unwrap();
}

/// Every key `scenarios/README.md` documents, as a dotted path (array-of-table keys of
/// `[[events]]` left out: `--set` addresses tables).
fn documented_keys() -> Vec<String> {
    let readme = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/README.md"
    ))
    .unwrap();
    let mut keys = Vec::new();
    let mut section: Option<String> = None;
    for line in readme.lines() {
        if line.starts_with("## The shipped") {
            break;
        }
        if line.starts_with("## Top level") {
            section = Some(String::new());
        } else if line.starts_with("## `[") || line.starts_with("### `[") {
            let name = line.split('`').nth(1).unwrap().trim_matches(['[', ']']);
            section = (name != "events").then(|| format!("{name}."));
        } else if let (Some(s), Some(rest)) = (&section, line.strip_prefix("| `")) {
            let key = rest.split('`').next().unwrap();
            // `[controller]`'s table of kinds lists values, not keys.
            if key
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
                && !(s == "controller." && ["pid", "mpc", "nominal", "ilc"].contains(&key))
            {
                keys.push(format!("{s}{key}"));
            }
        }
    }
    keys
}

#[test]
fn every_documented_key_given_a_wrong_type_or_a_non_finite_or_absurd_value_exits_two_naming_it() {
    let keys = documented_keys();
    assert!(keys.len() >= 55, "{keys:?}");
    for base in [
        "grub/default",
        "king_louie/steps_nominal_0lb",
        "carr/x_axis_mpc_single",
    ] {
        for key in &keys {
            let mut values = vec!["[[[1]]]"];
            // The CARR's late checks come after its identification: types only there.
            if base != "carr/x_axis_mpc_single" {
                values.extend(["nan", "-inf", "-1e308", "1e300"]);
            }
            for v in values {
                let set = format!("{key}={v}");
                let (code, _, err) = softctl(&["check", base, "--set", &set]);
                assert_eq!(code, 2, "{base} --set {set}: {err}");
                // The key, or its section where the whole section does not apply
                // (`controller.mrac` without MRAC); a payload in kg where the base gives
                // lb is refused as two payloads.
                let parts: Vec<&str> = key.split('.').collect();
                let named =
                    (parts.len().min(2)..=parts.len()).any(|n| err.contains(&parts[..n].join(".")));
                assert!(
                    (named || err.contains("not both")) && !err.contains("panicked"),
                    "{base} --set {set}: {err}"
                );
            }
        }
    }
}

#[test]
fn metrics_that_would_start_after_the_run_ends_are_refused() {
    let (code, _, err) = softctl(&["check", "grub/default", "--set", "metrics.start_s=60"]);
    assert_eq!(code, 2);
    assert!(
        err.contains("metrics.start_s: must be before the end of the run (60 s)"),
        "{err}"
    );
    let (code, _, err) = softctl(&["check", "grub/default", "--set", "metrics.start_s=59.5"]);
    assert_eq!(code, 0, "{err}");
}

/// With no scenario, `run` is paper A's pick-and-place under its nominal MPC, its
/// MRAC/MPC and the offset-free nominal MPC, each logged, printed side by side.
#[test]
fn the_default_run_is_the_pick_and_place_side_by_side() {
    let dir = scratch("default");
    let (code, out, err) = softctl(&["run", "-o", dir.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("Paper A's pick-and-place"), "{out}");
    let table = &out[out.find("Paper A's pick-and-place").unwrap()..];
    for controller in ["Paper nominal", "MRAC/MPC", "offset-free"] {
        assert!(table.contains(controller), "{table}");
    }
    let mean = table
        .lines()
        .find(|l| l.starts_with("mean q_goal error"))
        .expect("a mean row");
    assert_eq!(mean.matches("deg").count(), 3, "{mean}");
    for name in [
        "pick_place_paper_nominal",
        "pick_place_mrac_mpc",
        "pick_place_nominal",
    ] {
        assert!(dir.join(format!("{name}.mcap")).is_file(), "{name}");
    }
}

/// `--live` takes one logged run and a positive speed; its options need it.
#[test]
fn live_options_are_checked_before_anything_runs() {
    for (args, words) in [
        (
            vec!["run", "grub/default", "--live", "--no-log"],
            "--live serves one run's log",
        ),
        (
            vec!["run", "grub/default", "carr/x_axis_pid", "--live"],
            "give one scenario",
        ),
        (
            vec!["run", "grub/default", "--live", "--speed", "0"],
            "--speed must be > 0",
        ),
        (
            vec!["run", "grub/default", "--live", "--speed", "nan"],
            "--speed must be > 0",
        ),
        (vec!["run", "grub/default", "--port", "9000"], "--live"),
    ] {
        let (code, _, err) = softctl(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(words), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}
