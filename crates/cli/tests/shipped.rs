//! Every shipped scenario parses, reads back the same when written out, runs and
//! writes a log that holds every tick; and the experiments of the README give the
//! figures the README prints, to the printed digits.

use softctl_cli::engine::STATE;
use softctl_cli::scenario::Override;
use softctl_cli::shipped::SHIPPED;
use softctl_cli::{run, RunOptions, ScenarioFile};

/// No log, every tick kept.
const SILENT: RunOptions = RunOptions {
    out_dir: None,
    no_log: true,
    live: None,
    keep_ticks: true,
};

fn load(name: &str, sets: &[&str]) -> ScenarioFile {
    let sets: Vec<Override> = sets.iter().map(|s| s.parse().unwrap()).collect();
    ScenarioFile::load(format!("scenarios/{name}"), &sets).unwrap()
}

#[test]
fn every_shipped_scenario_round_trips_runs_and_logs() {
    assert!(SHIPPED.len() >= 40, "{} shipped", SHIPPED.len());
    let dir = std::env::temp_dir().join(format!("softctl-shipped-{}", std::process::id()));
    for (path, _) in SHIPPED {
        let file = load(path, &[]);
        let back = ScenarioFile::parse(&file.to_toml(), &[]).unwrap();
        let mut expected = file.scenario.clone();
        expected.name = back.scenario.name.clone();
        assert_eq!(back.scenario, expected, "{path}");
        softctl_cli::check(&file).unwrap_or_else(|e| panic!("{path}: {e}"));
        // Two seconds of each, or to just past its last event but at most 250 s (the
        // hour-long soak's first four events; the θ₀ runs they start from run in full,
        // once).
        let length = file
            .scenario
            .events
            .last()
            .map_or(2.0, |e| (e.t_s + 2.0).ceil().min(250.0));
        let duration = format!("duration_s={length}");
        let mut short = load(path, &[&duration, "log.mcap=true"]);
        short.scenario.events.retain(|e| e.t_s < length);
        let out = run(
            &short,
            &RunOptions {
                out_dir: Some(dir.clone()),
                no_log: false,
                live: None,
                keep_ticks: true,
            },
        )
        .unwrap_or_else(|e| panic!("{path}: {e}"));
        let log = out.log.as_ref().expect("a log");
        let topic = &out.memory.topics()[STATE].name;
        let state = softctl_cli::log::read_topic(log, topic).unwrap();
        assert_eq!(state.len(), out.memory.len(), "{path}");
        assert_eq!(
            out.memory.len(),
            (length / out.dt_control).round() as usize,
            "{path}"
        );
        assert!(out.metrics.0.iter().any(|(_, v)| v.is_finite()), "{path}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// Runs `name` without a log and checks `metric` (deg for angles in rad, as printed)
/// against the README's figure to its printed digits.
fn figures(name: &str, expected: &[(&str, f64, usize)]) {
    let out = run(&load(name, &[]), &SILENT).unwrap_or_else(|e| panic!("{name}: {e}"));
    for &(metric, value, digits) in expected {
        let v = out
            .metrics
            .get(metric)
            .unwrap_or_else(|| panic!("{name}: no {metric}"));
        let v = if metric.ends_with("_rad") && !name.starts_with("carr/") {
            v.to_degrees()
        } else {
            v
        };
        // Within half a unit of the last printed digit.
        let half = 0.5 * 10f64.powi(-(digits as i32)) + 1e-9;
        assert!(
            (v - value).abs() <= half,
            "{name}: {metric} = {v}, printed {value}"
        );
    }
}

#[test]
fn the_grub_experiments_give_the_readme_figures() {
    let rms = "rms_error_rad";
    let goal = "goal_error_rad";
    let rise = "rise_time_s";
    figures(
        "grub/table1_nominal.toml",
        &[(rms, 3.86, 2), (goal, 0.12, 2), (rise, 0.29, 2)],
    );
    figures(
        "grub/table1_mrac_mpc.toml",
        &[(rms, 4.24, 2), (goal, 0.11, 2), (rise, 0.72, 2)],
    );
    figures(
        "grub/wrong_model_nominal.toml",
        &[(rms, 6.82, 2), (goal, 3.90, 2)],
    );
    figures(
        "grub/wrong_model_mrac_mpc.toml",
        &[(rms, 4.35, 2), (goal, 0.18, 2)],
    );
    figures(
        "grub/wrong_model_mrac_input.toml",
        &[(rms, 5.51, 2), (goal, 1.71, 2)],
    );
    figures("grub/rls.toml", &[("inertia_estimate_kg_m2", 0.1008, 4)]);
}

#[test]
fn an_iteration_budget_caps_every_solve_and_still_applies_a_feasible_input() {
    // The Grub's Table I steps for 25 s (two setpoint switches): the default budget
    // never binds, so some solves need more than one working-set change; a budget of
    // one caps every solve, the capped ones are counted as solver failures, and the
    // inputs stay finite and inside the valves' range.
    use softctl_cli::engine::{CONTROLLER, INPUT};
    let base = ["duration_s=25"];
    let free = run(&load("grub/table1_mrac_mpc.toml", &base), &SILENT).unwrap();
    let capped = run(
        &load(
            "grub/table1_mrac_mpc.toml",
            &["duration_s=25", "controller.mpc.max_iter=1"],
        ),
        &SILENT,
    )
    .unwrap();
    let iterations = |o: &softctl_cli::RunOutput| {
        o.memory
            .column(CONTROLLER, "solver_iterations")
            .unwrap()
            .into_iter()
            .fold(0.0, f64::max)
    };
    assert!(iterations(&free) > 1.0);
    assert_eq!(free.metrics.get("solver_failures"), Some(0.0));
    assert_eq!(iterations(&capped), 1.0);
    assert!(capped.metrics.get("solver_failures").unwrap() > 0.0);
    let p_max = softctl_plant::grub::Grub::default().params.joint.p_max;
    for field in ["p_plus_des_pa", "p_minus_des_pa"] {
        let u = capped.memory.column(INPUT, field).unwrap();
        assert!(u.iter().all(|p| p.is_finite() && (0.0..=p_max).contains(p)));
    }
}

#[test]
fn re_condensing_only_moved_models_keeps_king_louie_within_five_percent() {
    // The 3 lb steps (50 s, the offset-free estimate): at the default tolerance most
    // joint ticks keep their condensed model, and every link's q_goal and RMS errors
    // stay within 5 % of re-condensing every tick (the README's claim, 1.8 % measured).
    let name = "king_louie/steps_nominal_3lb.toml";
    let exact = run(
        &load(name, &["controller.mpc.recondense_tolerance=0"]),
        &SILENT,
    )
    .unwrap();
    let lazy = run(&load(name, &[]), &SILENT).unwrap();
    for link in ["link2", "link3", "link4"] {
        for metric in ["goal_error_rad", "rms_error_rad"] {
            let key = format!("{link}.{metric}");
            let (a, b) = (
                exact.metrics.get(&key).unwrap(),
                lazy.metrics.get(&key).unwrap(),
            );
            assert!((b - a).abs() <= 0.05 * a, "{key}: {a} → {b}");
            assert_ne!(a, b, "{key}: the tolerance changed nothing");
        }
    }
}

#[test]
fn the_rls_inertia_is_within_five_percent_0_4_s_after_the_first_step_over_five_seeds() {
    // From a tenfold-low guess (0.01 kg·m²), 100 Hz sensors under the 20 Hz MPC, the
    // truth 0.0999 kg·m² (paper A: ±5 % within 0.4 s of the first step).
    for seed in 1..=5 {
        let seed = format!("seed={seed}");
        let out = run(&load("grub/rls.toml", &[&seed]), &SILENT).unwrap();
        let (est, truth) = (
            out.metrics.get("inertia_estimate_kg_m2").unwrap(),
            out.metrics.get("inertia_truth_kg_m2").unwrap(),
        );
        let settle = out.metrics.get("inertia_settling_s").unwrap();
        assert!(
            settle <= 0.4,
            "{seed}: within ±5 % only {settle} s after the first step"
        );
        assert!(
            (est - truth).abs() < 0.01 * truth,
            "{seed}: {est} vs {truth}"
        );
    }
}

#[test]
fn the_king_louie_experiments_give_the_readme_figures() {
    let l = |n: usize, m: &str| format!("link{n}.{m}");
    let rows: [(&str, [f64; 3], [f64; 3]); 6] = [
        (
            "king_louie/steps_paper_nominal_0lb.toml",
            [7.37, 4.98, 6.20],
            [4.57, 2.58, 2.60],
        ),
        (
            "king_louie/steps_nominal_0lb.toml",
            [6.78, 4.67, 5.86],
            [0.14, 0.05, 0.06],
        ),
        (
            "king_louie/steps_mrac_mpc_0lb.toml",
            [6.78, 5.63, 7.54],
            [0.41, 0.47, 1.11],
        ),
        (
            "king_louie/steps_paper_nominal_3lb.toml",
            [32.01, 17.77, 9.77],
            [31.40, 17.05, 7.28],
        ),
        (
            "king_louie/steps_nominal_3lb.toml",
            [7.17, 4.90, 5.86],
            [0.44, 0.06, 0.07],
        ),
        (
            "king_louie/steps_mrac_mpc_3lb.toml",
            [11.38, 7.40, 7.97],
            [3.24, 1.69, 1.62],
        ),
    ];
    for (name, rms, goal) in rows {
        let keys: Vec<(String, f64)> = (0..3)
            .flat_map(|k| {
                [
                    (l(k + 2, "rms_error_rad"), rms[k]),
                    (l(k + 2, "goal_error_rad"), goal[k]),
                ]
            })
            .collect();
        let expected: Vec<(&str, f64, usize)> =
            keys.iter().map(|(k, v)| (k.as_str(), *v, 2)).collect();
        figures(name, &expected);
    }
    // Pick-and-place, q_goal error.
    for (name, goal, digits) in [
        (
            "king_louie/pick_place_paper_nominal.toml",
            [14.63, 8.14, 4.76],
            2,
        ),
        ("king_louie/pick_place_nominal.toml", [0.39, 0.08, 0.05], 2),
        ("king_louie/pick_place_mrac_mpc.toml", [0.87, 0.81, 1.32], 2),
    ] {
        let keys: Vec<String> = (2..5).map(|n| l(n, "goal_error_rad")).collect();
        let expected: Vec<(&str, f64, usize)> = keys
            .iter()
            .zip(goal)
            .map(|(k, v)| (k.as_str(), v, digits))
            .collect();
        figures(name, &expected);
    }
}

#[test]
fn the_carr_experiments_give_the_readme_table4() {
    let rows: [(&str, f64, f64, f64); 8] = [
        ("carr/x_axis_pid.toml", 0.0130, 0.0005, 0.4),
        ("carr/x_axis_ilc.toml", 0.399, 0.0056, 103.0),
        ("carr/x_axis_mpc_single.toml", 0.0044, 0.0005, -0.1),
        ("carr/x_axis_mpc_dual.toml", 0.0045, 0.0005, -0.1),
        ("carr/x_and_y_pid.toml", 0.0064, 0.0056, 1.0),
        ("carr/x_and_y_mpc_single.toml", 0.0022, 0.0013, 0.6),
        ("carr/rapid_x_pid.toml", 0.0126, 0.0055, 1.1),
        ("carr/rapid_x_mpc_single.toml", 0.0041, 0.0012, -0.5),
    ];
    for (name, rx, ry, os) in rows {
        let digits = if rx >= 0.1 { 3 } else { 4 };
        let os_digits = if os >= 100.0 { 0 } else { 1 };
        figures(
            name,
            &[
                ("rmse_x_rad", rx, digits),
                ("rmse_y_rad", ry, 4),
                ("overshoot_x_pct", os, os_digits),
            ],
        );
    }
    figures(
        "carr/x_axis_pid_paper_gains.toml",
        &[("rmse_x_rad", 0.19, 2)],
    );
}

#[test]
fn per_parameter_gains_adapt_only_their_entries_and_the_split_regressor_feeds_link_4() {
    // Γ on the gravity entries only: link 2's g₂ (row 1), links 3 and 4's second
    // gravity entry (row 9: g₃, and with the split regressor link 4's own g₄).
    let z = "0, 0, 0, 0, 0, 0, 0, 0";
    let text = format!(
        r#"
robot = "king-louie"
[plant]
payload_lb = 3.0
[controller]
kind = "mrac-mpc"
[controller.mrac]
regressor = "split"
gamma = [[0, 1e-2, {z}], [{z}, 0, 1e-2], [{z}, 0, 1e-3]]
[reference]
kind = "steps"
goals_deg = [[0, 0, 0], [10, -10, 10]]
hold_s = 4.0
"#
    );
    let out = run(&ScenarioFile::parse(&text, &[]).unwrap(), &SILENT).unwrap();
    let theta = &out.theta;
    assert_eq!((theta.len(), theta[0].len()), (3, 10));
    for (l, row) in theta.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            let adapted = (l == 0 && j == 1) || (l > 0 && j == 9);
            assert_eq!(*v != 0.0, adapted, "link {}, parameter {j}: {v}", l + 2);
        }
    }
    // The payload pulls every link down: each adapted θ pushes back.
    let omega = out
        .memory
        .column(softctl_cli::engine::CONTROLLER, "omega4_rad_s2")
        .unwrap();
    assert!(
        omega.iter().any(|w| w.abs() > 1.0),
        "link 4's Ω never moved"
    );
}

#[test]
fn the_shipped_sweeps_parse_and_name_shipped_bases() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../sweeps");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let sweep = softctl_cli::sweep::Sweep::load(&path).unwrap();
            assert!(sweep.points.len() >= 2, "{}", path.display());
            for base in sweep.bases() {
                ScenarioFile::load(base, &[]).unwrap();
            }
            n += 1;
        }
    }
    assert!(n >= 2);
}

#[test]
fn theta_out_and_theta0_file_round_trip() {
    let dir = std::env::temp_dir().join(format!("softctl-theta-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let theta = dir.join("theta.json");
    let text = |extra: &str| {
        format!(
            r#"
robot = "grub"
duration_s = 6.0
[controller]
kind = "mrac-mpc"
[controller.mrac]
{extra}
[reference]
kind = "steps"
goals_deg = [0, 20]
hold_s = 3.0
[log]
mcap = false
theta_out = {:?}
"#,
            theta.display().to_string()
        )
    };
    let options = RunOptions {
        out_dir: None,
        no_log: false,
        live: None,
        keep_ticks: true,
    };
    let first = run(&ScenarioFile::parse(&text(""), &[]).unwrap(), &options).unwrap();
    assert!(first.theta[0].iter().any(|v| *v != 0.0));
    // A second run started from the file, with Γ = σ = 0, keeps that θ and writes it back.
    let again = text(&format!(
        "gamma = 0.0\nsigma = 0.0\ntheta0_file = {:?}",
        theta.display().to_string()
    ));
    let second = run(&ScenarioFile::parse(&again, &[]).unwrap(), &options).unwrap();
    assert_eq!(second.theta, first.theta);
    std::fs::remove_dir_all(dir).unwrap();
}

/// One transform of a `/tf` message: parent and child frames, translation, rotation
/// `[x, y, z, w]`.
type Transform = (String, String, [f64; 3], [f64; 4]);

/// The `/tf` messages of a log, decoded here from their CDR bytes (little-endian,
/// every primitive aligned to its size from the end of the 4-byte header).
fn frames_of(log: &std::path::Path) -> Vec<Vec<Transform>> {
    struct Cdr<'a>(&'a [u8], usize);
    impl Cdr<'_> {
        fn take(&mut self, n: usize) -> &[u8] {
            self.1 = self.1.div_ceil(n.min(8)) * n.min(8);
            let out = &self.0[4 + self.1..4 + self.1 + n];
            self.1 += n;
            out
        }
        fn u32(&mut self) -> u32 {
            u32::from_le_bytes(self.take(4).try_into().unwrap())
        }
        fn f64(&mut self) -> f64 {
            f64::from_le_bytes(self.take(8).try_into().unwrap())
        }
        fn string(&mut self) -> String {
            let n = self.u32() as usize;
            let bytes = &self.0[4 + self.1..4 + self.1 + n];
            self.1 += n;
            assert_eq!(bytes[n - 1], 0, "a CDR string ends in NUL");
            String::from_utf8(bytes[..n - 1].to_vec()).unwrap()
        }
    }
    let bytes = std::fs::read(log).unwrap();
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic != "/tf" {
            continue;
        }
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(
            (schema.name.as_str(), schema.encoding.as_str()),
            ("foxglove_msgs/msg/FrameTransforms", "ros2msg")
        );
        assert_eq!(m.channel.message_encoding, "cdr");
        assert_eq!(&m.data[..4], &[0, 1, 0, 0], "little-endian CDR");
        let mut c = Cdr(&m.data, 0);
        let n = c.u32();
        let frames = (0..n)
            .map(|_| {
                let (sec, nanosec) = (c.u32(), c.u32());
                assert_eq!(
                    u64::from(sec) * 1_000_000_000 + u64::from(nanosec),
                    m.log_time
                );
                let parent = c.string();
                let child = c.string();
                let t = [c.f64(), c.f64(), c.f64()];
                let r = [c.f64(), c.f64(), c.f64(), c.f64()];
                (parent, child, t, r)
            })
            .collect();
        assert_eq!(4 + c.1, m.data.len(), "nothing after the last transform");
        out.push(frames);
    }
    out
}

#[test]
fn the_3d_frames_are_the_plants_forward_kinematics() {
    use nalgebra::{Quaternion, SVector, UnitQuaternion, Vector3};
    let dir = std::env::temp_dir().join(format!("softctl-tf-{}", std::process::id()));
    let options = RunOptions {
        out_dir: Some(dir.clone()),
        no_log: false,
        live: None,
        keep_ticks: true,
    };
    // King Louie: each link in its parent (link 1 in the world); composed from the
    // world down, the frames are the chain's forward kinematics each tick.
    let out = run(
        &load("king_louie/steps_nominal_0lb.toml", &["duration_s=12.0"]),
        &options,
    )
    .unwrap();
    let frames = frames_of(out.log.as_ref().unwrap());
    assert_eq!(frames.len(), out.memory.len());
    let arm = softctl_plant::king_louie::KingLouie::default();
    for k in [0, 555, 1199] {
        let q = SVector::<f64, 4>::from_fn(|i, _| out.memory.row(STATE, k)[4 + i]);
        let poses = arm.chain().poses(&q);
        assert_eq!(frames[k].len(), 5);
        let (mut origin, mut rotation) = (Vector3::zeros(), UnitQuaternion::identity());
        for i in 0..4 {
            let (parent, child, t, r) = &frames[k][i];
            let want_parent = if i == 0 {
                "world".to_string()
            } else {
                format!("link{i}")
            };
            assert_eq!((parent, child), (&want_parent, &format!("link{}", i + 1)));
            let rq = UnitQuaternion::from_quaternion(Quaternion::new(r[3], r[0], r[1], r[2]));
            origin += rotation * Vector3::from(*t);
            rotation *= rq;
            assert!((origin - poses.origin[i]).norm() < 1e-12);
            assert!((rotation.to_rotation_matrix().matrix() - poses.rotation[i]).norm() < 1e-9);
        }
        let (parent, child, t, _) = &frames[k][4];
        assert_eq!((parent.as_str(), child.as_str()), ("link4", "gripper"));
        let tip = origin + rotation * Vector3::from(*t);
        assert!((tip - arm.end_effector_position(&q)).norm() < 1e-12);
    }
    // The CARR: the footplate frame carries the moving points to the lengths the
    // inverse kinematics gives (paper B Eq 1–4).
    let out = run(
        &load("carr/x_and_y_mpc_single.toml", &["duration_s=6.0"]),
        &options,
    )
    .unwrap();
    let frames = frames_of(out.log.as_ref().unwrap());
    let g = softctl_plant::carr::CarrGeometry::default();
    for k in [10, 77] {
        let row = out.memory.row(STATE, k);
        let (_, _, t, r) = &frames[k][0];
        let rq = UnitQuaternion::from_quaternion(Quaternion::new(r[3], r[0], r[1], r[2]));
        let lengths = g.lengths(&nalgebra::Vector2::new(row[0], row[1]));
        for i in 0..4 {
            let p = Vector3::from(*t) + rq * g.mp[i];
            assert!(
                ((g.ufp[i] - p).norm() - lengths[i]).abs() < 1e-12,
                "muscle {i}"
            );
        }
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// The messages on `topic` of 45 s of `grub/pick_place` (its payload attached at 20 s,
/// removed at 40 s), as `(t, JSON)`, each checked to carry the schema `schema`.
fn pick_place_messages(name: &str, topic: &str, schema: &str) -> Vec<(f64, serde_json::Value)> {
    let dir = std::env::temp_dir().join(format!("softctl-{name}-{}", std::process::id()));
    let out = run(
        &load("grub/pick_place.toml", &["duration_s=45.0"]),
        &RunOptions {
            out_dir: Some(dir.clone()),
            no_log: false,
            live: None,
            keep_ticks: true,
        },
    )
    .unwrap();
    let bytes = std::fs::read(out.log.as_ref().unwrap()).unwrap();
    let messages = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == topic)
        .map(|m| {
            assert_eq!(m.channel.schema.as_ref().unwrap().name, schema);
            (
                m.log_time as f64 * 1e-9,
                serde_json::from_slice(&m.data).unwrap(),
            )
        })
        .collect();
    std::fs::remove_dir_all(dir).unwrap();
    messages
}

#[test]
fn payload_events_are_logged_as_foxglove_log_messages() {
    let events: Vec<(f64, String)> = pick_place_messages("events", "/events", "foxglove.Log")
        .into_iter()
        .map(|(t, v)| (t, v["message"].as_str().unwrap().to_string()))
        .collect();
    assert_eq!(events.len(), 2, "{events:?}");
    assert!((events[0].0 - 20.0).abs() < 1e-9 && events[0].1.contains("1.361 kg"));
    assert!((events[1].0 - 40.0).abs() < 1e-9 && events[1].1 == "payload removed");
}

#[test]
fn the_scene_draws_the_robot_once_and_the_payload_between_its_events() {
    let scene = pick_place_messages("scene", "/scene", "foxglove.SceneUpdate");
    let ids = |v: &serde_json::Value, k: &str| -> Vec<String> {
        v[k].as_array()
            .unwrap()
            .iter()
            .map(|e| e["id"].as_str().unwrap().to_string())
            .collect()
    };
    assert_eq!(scene.len(), 3, "{scene:?}");
    // t = 0: the link, frame-locked to its /tf frame; no payload yet.
    assert_eq!(
        (scene[0].0, ids(&scene[0].1, "entities")),
        (0.0, vec!["link".to_string()])
    );
    assert_eq!(scene[0].1["entities"][0]["frame_id"], "grub_link");
    assert_eq!(scene[0].1["entities"][0]["frame_locked"], true);
    // 20 s: 3 lb attached at the tip; 40 s: removed.
    assert!((scene[1].0 - 20.0).abs() < 1e-9);
    assert_eq!(ids(&scene[1].1, "entities"), ["payload"]);
    assert_eq!(scene[1].1["entities"][0]["frame_id"], "grub_tip");
    assert!((scene[2].0 - 40.0).abs() < 1e-9);
    assert_eq!(ids(&scene[2].1, "deletions"), ["payload"]);
}

#[test]
fn payload_events_at_the_first_and_the_last_tick_apply() {
    // Attached at t = 0 (before the first measurement) and removed at the last tick.
    let text = r#"
robot = "grub"
duration_s = 2.0
[plant]
payload_kg = 0.0
[[events]]
t_s = 0.0
payload_lb = 3.0
[[events]]
t_s = 1.95
payload_kg = 0.0
[controller]
kind = "mpc"
[reference]
kind = "steps"
goals_deg = [0]
hold_s = 2.0
"#;
    let out = run(&ScenarioFile::parse(text, &[]).unwrap(), &SILENT).unwrap();
    let payload = out.memory.column(STATE, "payload_kg").unwrap();
    assert_eq!(payload.len(), 40);
    assert!((payload[0] - softctl_plant::grub::PAPER_PAYLOAD_KG).abs() < 1e-12);
    assert!(payload[1..39].iter().all(|p| *p == payload[0]));
    assert_eq!(payload[39], 0.0);
}

#[test]
fn the_online_metrics_equal_the_whole_column_metrics_to_the_bit() {
    // One run of each robot and controller family, steps and sines, RLS included.
    for (name, sets) in [
        ("grub/rls.toml", vec!["duration_s=30.0"]),
        ("grub/pick_place.toml", vec![]),
        ("king_louie/steps_mrac_mpc_3lb.toml", vec![]),
        (
            "king_louie/sine_paper_nominal_3lb.toml",
            vec!["duration_s=20.0"],
        ),
        ("carr/x_axis_mpc_single.toml", vec![]),
        ("carr/rapid_x_pid.toml", vec![]),
    ] {
        let file = load(name, &sets);
        let out = run(&file, &SILENT).unwrap();
        let inputs = out.metrics_inputs;
        let batch = softctl_cli::metrics::of_run_batch(file.scenario.robot, &out.memory, &inputs);
        // (CARR's runs append their identified models after these.)
        assert!(batch.0.len() <= out.metrics.0.len(), "{name}");
        for ((bn, bv), (on, ov)) in batch.0.iter().zip(&out.metrics.0) {
            assert_eq!(bn, on, "{name}");
            assert!(
                bv.to_bits() == ov.to_bits() || (bv.is_nan() && ov.is_nan()),
                "{name}: {bn} batch {bv}, online {ov}"
            );
        }
    }
}

#[test]
fn a_run_that_keeps_no_ticks_keeps_no_memory_and_the_same_metrics() {
    let file = load("king_louie/pick_place_nominal.toml", &["duration_s=220.0"]);
    let options = |keep_ticks| RunOptions {
        out_dir: None,
        no_log: true,
        live: None,
        keep_ticks,
    };
    let kept = run(&file, &options(true)).unwrap();
    let flat = run(&file, &options(false)).unwrap();
    assert_eq!(kept.memory.len(), 22_000);
    assert!(flat.memory.is_empty());
    assert_eq!(flat.ticks, kept.ticks);
    assert_eq!(flat.metrics, kept.metrics);
}
