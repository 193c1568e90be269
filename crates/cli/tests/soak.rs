//! The soak: one simulated hour of King Louie under MRAC/MPC with 3 lb picked up and put
//! down every 60 s, sensor noise on (`scenarios/king_louie/soak_1h.toml`). No NaN
//! anywhere in the metrics, θ finite and bounded, no limit cycle flagged, every link in
//! its range, and the process's memory high-water mark flat from ten minutes to the
//! hour. About a minute of wall time in release, so it is not part of `make test`:
//! `make soak` runs it.

use softctl_cli::scenario::Override;
use softctl_cli::{run, RunOptions, ScenarioFile};

/// The process's peak resident memory so far, kB (Linux: `VmHWM`).
fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[test]
#[ignore = "a minute in release: make soak"]
fn an_hour_of_payload_changes_stays_finite_bounded_stable_and_flat() {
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
