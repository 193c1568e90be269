//! Muscle identification with paper B's budget (50 particles × 20 iterations) on 40 s
//! of data at 100 Hz for four muscles: target ≤ 100 ms. Serial, and with
//! `--features parallel` also the parallel evaluation.
//!
//! `cargo bench -p softctl-adapt --features parallel --bench identify`

use criterion::{criterion_main, Criterion};
use softctl_adapt::identify::{identify_dual, identify_single, synthetic, IdentifySettings};
use std::hint::black_box;
use std::time::Duration;

fn bench(c: &mut Criterion) {
    let single = synthetic::single_model();
    let dual = synthetic::dual_model();
    let settings = IdentifySettings::default(); // paper B: W 0.9, C 2/2, 50 × 20
    let mut g = c.benchmark_group("identify_50x20_40s_100Hz_4_muscles");
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    g.bench_function("single_serial", |b| {
        b.iter(|| identify_single::<50, 4>(black_box(&single.recording()), &settings).unwrap())
    });
    g.bench_function("dual_serial", |b| {
        b.iter(|| identify_dual::<50>(black_box(&dual.upper()), &dual.lower(), &settings).unwrap())
    });
    #[cfg(feature = "parallel")]
    {
        use softctl_adapt::identify::{identify_dual_parallel, identify_single_parallel};
        g.bench_function("single_parallel", |b| {
            b.iter(|| {
                identify_single_parallel::<50, 4>(black_box(&single.recording()), &settings)
                    .unwrap()
            })
        });
        g.bench_function("dual_parallel", |b| {
            b.iter(|| {
                identify_dual_parallel::<50>(black_box(&dual.upper()), &dual.lower(), &settings)
                    .unwrap()
            })
        });
    }
    g.finish();
}

mod group {
    //! criterion's generated group function (undocumented by the macro).
    #![allow(missing_docs)]
    use super::bench;
    criterion::criterion_group!(benches, bench);
}
criterion_main!(group::benches);
