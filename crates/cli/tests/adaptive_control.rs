//! Paper A's claims, checked on the shipped scenarios: MRAC/MPC keeps its accuracy
//! under a payload the controller was not told about (King Louie's Table II, the Grub
//! with a model identified without the payload), recovers after the payload is picked
//! up and put down (the pick-and-place trial), and both robots are stable over the
//! paper's envelope (0–3 lb every 0.25 lb; King Louie's steps and sine). And the soak
//! (ignored by `make test`, about a minute in release: `make soak`): one simulated hour
//! of King Louie under MRAC/MPC with 3 lb picked up and put down every 60 s, sensor noise
//! on (`scenarios/king_louie/soak_1h.toml`): no NaN in the metrics, θ finite and
//! bounded, no limit cycle, every link in its range, and the process's memory
//! high-water mark flat from ten minutes to the hour.

use softctl_cli::engine::{REFERENCE, STATE};
use softctl_cli::scenario::Override;
use softctl_cli::sweep::Sweep;
use softctl_cli::{run, RunOptions, RunOutput, ScenarioFile};
use std::path::Path;

const SILENT: RunOptions = RunOptions {
    out_dir: None,
    no_log: true,
    live: None,
    keep_ticks: true,
};

fn scenario(name: &str, sets: &[&str]) -> ScenarioFile {
    let sets: Vec<Override> = sets.iter().map(|s| s.parse().unwrap()).collect();
    let path = if name.contains('/') {
        format!("scenarios/{name}.toml")
    } else {
        format!("scenarios/king_louie/{name}.toml")
    };
    ScenarioFile::load(path, &sets).unwrap()
}

fn run_scenario(name: &str) -> RunOutput {
    run(&scenario(name, &[]), &SILENT).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Mean over links 2–4 of a per-link metric, in degrees.
fn mean_deg(out: &RunOutput, metric: &str) -> f64 {
    (2..5)
        .map(|n| out.metrics.get(&format!("link{n}.{metric}")).unwrap())
        .sum::<f64>()
        .to_degrees()
        / 3.0
}

#[test]
fn table_ii_mrac_halves_the_nominal_error_under_an_unknown_3_lb() {
    let nominal = mean_deg(&run_scenario("steps_paper_nominal_3lb"), "goal_error_rad");
    let mrac = mean_deg(&run_scenario("steps_mrac_mpc_3lb"), "goal_error_rad");
    assert!(
        mrac <= 0.5 * nominal,
        "3 lb: MRAC/MPC {mrac:.2}° vs nominal {nominal:.2}°"
    );
    let nominal = mean_deg(&run_scenario("steps_paper_nominal_0lb"), "goal_error_rad");
    let mrac = mean_deg(&run_scenario("steps_mrac_mpc_0lb"), "goal_error_rad");
    assert!(
        mrac <= nominal + 0.5,
        "no load: MRAC/MPC {mrac:.2}° vs nominal {nominal:.2}°"
    );
}

/// `|q − q_goal|` of links 2–4 at time `t`, averaged, degrees.
fn error_at(out: &RunOutput, t: f64) -> f64 {
    let k = out.memory.t().iter().position(|s| *s >= t - 1e-9).unwrap();
    (2..5)
        .map(|n| {
            let q = out.memory.column(STATE, &format!("q{n}_rad")).unwrap()[k];
            let goal = out
                .memory
                .column(REFERENCE, &format!("q_goal{n}_rad"))
                .unwrap()[k];
            (q - goal).abs()
        })
        .sum::<f64>()
        .to_degrees()
        / 3.0
}

#[test]
fn pick_and_place_mrac_recovers_within_20_s_of_each_payload_event() {
    let nominal = run_scenario("pick_place_paper_nominal");
    let mrac = run_scenario("pick_place_mrac_mpc");
    // 3 lb attached at 90 s and removed at 210 s; each hold is 10 s, so the end of the
    // second hold after an event is 20 s after it.
    let end = |t: f64| t + 20.0 - 0.01;
    let (n, m) = (error_at(&nominal, end(90.0)), error_at(&mrac, end(90.0)));
    assert!(
        m < 1.0 && m < n,
        "loaded: MRAC/MPC {m:.2}° vs nominal {n:.2}°"
    );
    let (n, m) = (error_at(&nominal, end(210.0)), error_at(&mrac, end(210.0)));
    assert!(
        m < 1.0 && m < n,
        "put down: MRAC/MPC {m:.2}° vs nominal {n:.2}°"
    );
}

#[test]
fn grub_with_a_model_identified_without_the_payload_mrac_beats_nominal() {
    // Table I's Grub with 3 lb, the controller's model without the tip mass.
    let nominal = run_scenario("grub/wrong_model_nominal");
    let mrac = run_scenario("grub/wrong_model_mrac_mpc");
    for metric in ["rms_error_rad", "goal_error_rad"] {
        let (n, m) = (
            nominal.metrics.get(metric).unwrap(),
            mrac.metrics.get(metric).unwrap(),
        );
        assert!(m < n, "{metric}: MRAC/MPC {m} vs nominal {n}");
    }
}

/// Runs a sweep of `base` over `grid` (TOML lines) and checks every point: finished,
/// not flagged oscillating, every link inside the ±120° joint range.
fn envelope_holds(base: &str, grid: &str) -> usize {
    let path = if base.contains('/') {
        format!("scenarios/{base}.toml")
    } else {
        format!("scenarios/king_louie/{base}.toml")
    };
    let text = format!("base = \"{path}\"\n[grid]\n{grid}\n");
    let sweep = Sweep::parse(&text, base, Path::new("")).unwrap();
    let table = sweep.run(None, None).unwrap();
    let status = table.columns.iter().position(|c| c == "status").unwrap();
    for row in &table.rows {
        assert_eq!(row[status], "ok", "{base}: {row:?}");
    }
    let oscillating = table.column("oscillating").unwrap();
    let payload = table.column("plant.payload_lb").unwrap();
    for (i, o) in oscillating.iter().enumerate() {
        assert_eq!(*o, 0.0, "{base}: {} lb flagged oscillating", payload[i]);
        let grub = table.column("peak_angle_rad");
        let links: Vec<(usize, f64)> = match &grub {
            Some(peak) => vec![(1, peak[i])],
            None => (2..5)
                .map(|n| {
                    (
                        n,
                        table.column(&format!("link{n}.peak_angle_rad")).unwrap()[i],
                    )
                })
                .collect(),
        };
        for (n, peak) in links {
            assert!(
                peak.is_finite() && peak <= 120f64.to_radians(),
                "{base}: {} lb, link {n} reached {:.1}°",
                payload[i],
                peak.to_degrees()
            );
        }
    }
    table.rows.len()
}

#[test]
fn the_envelope_0_to_3_lb_has_no_limit_cycle_and_stays_in_range() {
    let payloads = "\"plant.payload_lb\" = [0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, \
                    2.25, 2.5, 2.75, 3.0]";
    let runs: usize = [
        "steps_paper_nominal_3lb",
        "steps_mrac_mpc_3lb",
        "sine_paper_nominal_3lb",
        "sine_mrac_mpc_3lb",
    ]
    .iter()
    .map(|base| envelope_holds(base, payloads))
    .sum();
    assert_eq!(runs, 4 * 13);
    // The Grub, its model identified without the payload, nominal MPC and MRAC/MPC.
    let grub = format!("\"controller.kind\" = [\"mpc\", \"mrac-mpc\"]\n{payloads}");
    assert_eq!(envelope_holds("grub/wrong_model_nominal", &grub), 26);
}

/// The process's peak resident memory so far, kB (Linux: `VmHWM`).
fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[test]
#[ignore = "a minute in release: make soak"]
fn soak_an_hour_of_payload_changes_stays_finite_bounded_stable_and_flat() {
    let load = |sets: &[&str]| {
        let sets: Vec<Override> = sets.iter().map(|s| s.parse().unwrap()).collect();
        ScenarioFile::load("scenarios/king_louie/soak_1h.toml", &sets).unwrap()
    };
    let options = RunOptions {
        out_dir: Some(std::env::temp_dir().join(format!("softctl-soak-{}", std::process::id()))),
        no_log: false,
        live: None,
        keep_ticks: false,
    };
    // Ten minutes first (the events of those minutes): the high-water mark of a run a
    // sixth as long.
    let logged = |sets: &[&str]| {
        let mut file = load(sets);
        file.scenario.log.mcap = Some(true);
        file
    };
    let mut first = logged(&["duration_s=600.0"]);
    first.scenario.events.retain(|e| e.t_s < 600.0);
    run(&first, &options).unwrap();
    let short = peak_rss_kb();
    let out = run(&logged(&[]), &options).unwrap();
    let long = peak_rss_kb();
    assert_eq!(out.ticks, 360_000);
    for (name, v) in &out.metrics.0 {
        assert!(!v.is_nan(), "{name} is NaN");
    }
    assert_eq!(
        out.metrics.get("oscillating"),
        Some(0.0),
        "{:?}",
        out.metrics
    );
    for n in 2..5 {
        let peak = out.metrics.get(&format!("link{n}.peak_angle_rad")).unwrap();
        assert!(
            peak < 120f64.to_radians(),
            "link {n} reached {}°",
            peak.to_degrees()
        );
    }
    for row in &out.theta {
        for v in row {
            assert!(v.is_finite() && v.abs() < 100.0, "θ = {v}");
        }
    }
    if let (Some(short), Some(long)) = (short, long) {
        // The log's chunk index grows with the run (a few bytes per chunk); the rest
        // must not: within 4 MB of the ten-minute run's peak.
        assert!(
            long < short + 4096,
            "peak RSS {short} kB at 10 min, {long} kB at 1 h"
        );
        println!("peak RSS: {short} kB after 10 min, {long} kB after 1 h");
    }
    println!("{:?}", out.metrics);
    let _ = std::fs::remove_dir_all(options.out_dir.unwrap());
}
