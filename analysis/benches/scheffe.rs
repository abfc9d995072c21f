//! Nakaya analysis of 50 stimuli × 1000 participants × 10 word pairs (12.25 M judgements); the
//! target is < 1 s on one core. Simulation is outside the timed loop.

use criterion::{Criterion, criterion_group, criterion_main};
use lacelab_analysis::{AnalysisOptions, Method, Scale, SimulationSpec, analyse, simulate};

fn nakaya_50_by_1000_by_10(c: &mut Criterion) {
    let spec = SimulationSpec {
        method: Method::Nakaya,
        true_values: (0..50).map(|i| f64::from(i) / 25.0 - 1.0).collect(),
        n_replications: 1000,
        n_word_pairs: 10,
        noise_sd: 1.0,
        order_effect: 0.0,
        scale: Scale::FIVE_POINT,
        seed: 1,
    };
    let responses = simulate(&spec).expect("simulates");
    let options = AnalysisOptions {
        method: Some(Method::Nakaya),
        ..Default::default()
    };
    // Warm the studentized-range memo so the timing is the analysis itself (the two quantiles
    // are computed once per design).
    let _ = analyse(&responses, &options).expect("analyses");
    let mut group = c.benchmark_group("scheffe");
    group.sample_size(10);
    group.bench_function("nakaya_50x1000x10", |b| {
        b.iter(|| analyse(&responses, &options).expect("analyses"))
    });
    group.finish();
}

criterion_group!(benches, nakaya_50_by_1000_by_10);
criterion_main!(benches);
