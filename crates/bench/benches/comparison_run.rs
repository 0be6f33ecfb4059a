//! The whole 20 s `comparison` scenario (payload), both sides, one controller at a time: 10 000
//! ticks of the shared tick function with the delay lines, metrics and sample rows in memory (no
//! file output). Run: `cargo bench -p teleop-bench --bench comparison_run`.

use std::hint::black_box;
use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use teleop_scenario::Scenario;

fn comparison_run(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/comparison.toml");
    let scenario = Scenario::load(&path).expect("configs/comparison.toml loads");
    let mut group = c.benchmark_group("comparison 20 s run");
    group.sample_size(20);
    for kind in ["paper", "baseline"] {
        group.bench_function(kind, |b| {
            b.iter(|| {
                black_box(
                    teleop_sim::simulate(black_box(&scenario), kind)
                        .expect("the scenario has the controller")
                        .summary
                        .ticks,
                )
            })
        });
    }
    group.finish();
}

criterion_group!(benches, comparison_run);
criterion_main!(benches);
