//! Throughput of the optics models and the LUT: HG eval and sample, the woven BTDF with its
//! gradient, LUT bake at 128² and LUT lookup versus the analytic model.
//!
//! `cargo bench -p lacelab-btdf --bench optics`

use std::hint::black_box;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use glam::DVec3;
use lacelab_btdf::{
    BtdfLut, DirectModel, GapModel, HenyeyGreenstein, PathLength, Side, WovenBtdfParams,
    WovenModel, direction_from_angles,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const N: usize = 1024;

fn fabric() -> WovenModel {
    WovenModel {
        params: WovenBtdfParams {
            gap_transmittance: 0.02,
            k_d: 0.3,
            k_s: 0.5,
            tau: 0.4,
            rho: 0.8,
            g_diff: 0.2,
            g_spec: 0.9,
        },
        gap: GapModel::Occluded { aspect: 0.18 },
        path_length: PathLength::Secant,
        direct: DirectModel::None,
    }
}

fn pairs(seed: u64) -> Vec<(DVec3, DVec3)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..N)
        .map(|_| {
            let wi = direction_from_angles(
                rng.random::<f64>() * 75.0,
                rng.random::<f64>() * 360.0,
                Side::Front,
            );
            let wo = direction_from_angles(
                rng.random::<f64>() * 65.0,
                rng.random::<f64>() * 360.0,
                Side::Back,
            );
            (wi, wo)
        })
        .collect()
}

fn hg(c: &mut Criterion) {
    let lobe = HenyeyGreenstein::new(0.85);
    let dirs = pairs(1);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let us: Vec<[f64; 2]> = (0..N).map(|_| [rng.random(), rng.random()]).collect();
    let mut group = c.benchmark_group("hg");
    group.throughput(Throughput::Elements(N as u64));
    group.bench_function("eval", |b| {
        b.iter(|| {
            dirs.iter()
                .map(|(wi, wo)| lobe.eval(black_box(*wi), black_box(*wo)))
                .sum::<f64>()
        })
    });
    group.bench_function("sample", |b| {
        b.iter(|| {
            us.iter()
                .filter_map(|u| lobe.sample(black_box(*u)))
                .map(|s| s.pdf)
                .sum::<f64>()
        })
    });
    group.finish();
}

fn woven(c: &mut Criterion) {
    let model = fabric();
    let dirs = pairs(3);
    let mut group = c.benchmark_group("woven");
    group.throughput(Throughput::Elements(N as u64));
    group.bench_function("eval", |b| {
        b.iter(|| {
            dirs.iter()
                .map(|(wi, wo)| model.eval(black_box(*wi), black_box(*wo)))
                .sum::<f64>()
        })
    });
    group.bench_function("eval_with_gradient", |b| {
        let mut grad = [0.0; 8];
        b.iter(|| {
            dirs.iter()
                .map(|(wi, wo)| model.eval_with_gradient(black_box(*wi), *wo, &mut grad))
                .sum::<f64>()
        })
    });
    group.finish();
}

fn lut(c: &mut Criterion) {
    let model = fabric();
    let mut group = c.benchmark_group("lut");
    group.bench_function("bake_128", |b| {
        b.iter_batched(
            || model,
            |m| BtdfLut::bake(&m, 128).expect("bakeable"),
            BatchSize::SmallInput,
        )
    });
    let table = BtdfLut::bake(&model, 128).expect("bakeable");
    let dirs = pairs(4);
    group.throughput(Throughput::Elements(N as u64));
    group.bench_function("lookup_128", |b| {
        b.iter(|| {
            dirs.iter()
                .map(|(wi, wo)| table.eval(black_box(*wi), black_box(*wo)))
                .sum::<f64>()
        })
    });
    group.finish();
}

criterion_group!(benches, hg, woven, lut);
criterion_main!(benches);
