//! What paper B's PSO budget achieves on noise-free data from Table 2's models, against
//! the budget the 1 % recovery test uses.
//!
//! `cargo run --release -p softctl-adapt --example identify_budget`

use softctl_adapt::identify::{identify_dual, identify_single, synthetic, IdentifySettings};
use softctl_adapt::pso::PsoSettings;
use softctl_plant::pam_linear::PamLinear;
use std::time::Instant;

fn rel_err(fit: &PamLinear, truth: &PamLinear) -> f64 {
    let (a, b) = (fit.to_array(), truth.to_array());
    (0..3)
        .map(|i| ((a[i] - b[i]) / b[i]).abs())
        .fold(0.0, f64::max)
}

fn main() {
    let single = synthetic::single_model();
    let dual = synthetic::dual_model();
    let budgets = [
        ("paper: W 0.9, C 2/2, 50 x 20", PsoSettings::default()),
        (
            "constriction, 50 x 20",
            PsoSettings {
                iterations: 20,
                ..PsoSettings::constriction()
            },
        ),
        (
            "constriction, 50 x 150",
            PsoSettings {
                iterations: 150,
                ..PsoSettings::constriction()
            },
        ),
        (
            "constriction, 50 x 300",
            PsoSettings {
                iterations: 300,
                ..PsoSettings::constriction()
            },
        ),
    ];
    println!("max relative parameter error over (P1, P2, P3); 40 s at 100 Hz, 4 muscles");
    for (name, pso) in budgets {
        let mut line = format!("{name:32}");
        let mut worst: f64 = 0.0;
        let start = Instant::now();
        for seed in 0..5 {
            let s = IdentifySettings {
                pso: PsoSettings { seed, ..pso },
                ..IdentifySettings::default()
            };
            let fs = identify_single::<50, 4>(&single.recording(), &s).unwrap();
            let fd = identify_dual::<50>(&dual.upper(), &dual.lower(), &s).unwrap();
            let es = rel_err(&fs.model, &PamLinear::SINGLE);
            let ed = rel_err(&fd.upper.model, &PamLinear::UPPER)
                .max(rel_err(&fd.lower.model, &PamLinear::LOWER));
            worst = worst.max(es).max(ed);
            line += &format!(
                " | seed {seed}: single {:6.2} %, dual {:6.2} %",
                100.0 * es,
                100.0 * ed
            );
        }
        let per_run = start.elapsed().as_secs_f64() / 10.0 * 1e3;
        println!(
            "{line} | worst {:.2} %, {per_run:.1} ms per identification",
            100.0 * worst
        );
    }
}
