//! One RK4 step of each robot at its shipped plant rate, timed alone (four
//! evaluations of the truth model's derivative per step).
//!
//! `cargo bench -p softctl-plant --bench rk4`

use criterion::{criterion_main, Criterion};
use nalgebra::SVector;
use softctl_plant::grub::Grub;
use softctl_plant::king_louie::KingLouie;
use softctl_plant::units::{KG_PER_LB, PA_PER_PSI};
use softctl_plant::{rk4_step, Plant};
use std::hint::black_box;
use std::time::Duration;

/// Steps along a trajectory (not one state over and over): the input swings the
/// chambers so the arm moves through its range.
fn trajectory<P: Plant<NX, NU>, const NX: usize, const NU: usize>(
    plant: &P,
    x0: SVector<f64, NX>,
    input: impl Fn(usize) -> SVector<f64, NU>,
    h: f64,
    steps: usize,
) -> Vec<(SVector<f64, NX>, SVector<f64, NU>)> {
    let mut x = x0;
    (0..steps)
        .map(|k| {
            let u = input(k);
            let here = (x, u);
            x = rk4_step(plant, 0.0, &x, &u, h);
            here
        })
        .collect()
}

/// Times one RK4 step per iteration, cycling through the recorded `(state, input)`s.
fn time_steps<P: Plant<NX, NU>, const NX: usize, const NU: usize>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    plant: &P,
    states: &[(SVector<f64, NX>, SVector<f64, NU>)],
) {
    let mut k = 0;
    g.bench_function(name, |b| {
        b.iter(|| {
            let (x, u) = &states[k % states.len()];
            k += 1;
            rk4_step(black_box(plant), 0.0, black_box(x), u, 1e-3)
        })
    });
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("rk4_step");
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));

    let mut arm = KingLouie::default();
    arm.set_payload(3.0 * KG_PER_LB);
    let swing = |k: usize| {
        let s = (k as f64 * 1e-3 * 0.7).sin();
        SVector::<f64, 8>::from_fn(|i, _| {
            let side = if i < 4 { 1.0 } else { -1.0 };
            (10.0 + 6.0 * side * s) * PA_PER_PSI
        })
    };
    let x0 = SVector::<f64, 16>::from_fn(|i, _| if i >= 8 { 10.0 * PA_PER_PSI } else { 0.0 });
    let states = trajectory(&arm, x0, swing, 1e-3, 4000);
    time_steps(&mut g, "king_louie_1kHz_3lb", &arm, &states);

    let grub = Grub::default();
    let swing = |k: usize| {
        let s = (k as f64 * 1e-3 * 0.5).sin();
        SVector::<f64, 2>::new((12.0 + 8.0 * s) * PA_PER_PSI, (12.0 - 8.0 * s) * PA_PER_PSI)
    };
    let x0 = SVector::<f64, 4>::new(0.0, 0.0, 12.0 * PA_PER_PSI, 12.0 * PA_PER_PSI);
    let states = trajectory(&grub, x0, swing, 1e-3, 4000);
    time_steps(&mut g, "grub_1kHz", &grub, &states);
    g.finish();
}

mod group {
    //! criterion's generated group function (undocumented by the macro).
    #![allow(missing_docs)]
    use super::bench;
    criterion::criterion_group!(benches, bench);
}
criterion_main!(group::benches);
