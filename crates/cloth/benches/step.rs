//! Step cost: a 64×64-vertex sheet (stretch 8064 + shear 7938 + bending 7936 ≈ 24k
//! constraints), 1/60 s frames at 10 substeps × 1 iteration with the presets' chain solves,
//! on 1 and on 2 threads (the same frames). Criterion's time per frame t gives 10/t substeps/s.
//! `cargo bench -p lacelab-cloth --bench step`

use criterion::{Criterion, criterion_group, criterion_main};
use lacelab_cloth::step;

#[path = "common/sheet_64.rs"]
mod sheet;
use sheet::sheet_64;

fn bench_step(c: &mut Criterion) {
    for threads in [1, 2] {
        let (params, mut state) = sheet_64(threads);
        assert_eq!(lacelab_cloth::n_substeps(&params, 1.0 / 60.0), 10);
        // Let the sheet start moving so the frames measured are typical.
        for _ in 0..30 {
            step(&mut state, &params, 1.0 / 60.0);
        }
        c.bench_function(
            &format!("sheet_64x64_frame_10_substeps_{threads}_thread"),
            |b| b.iter(|| step(&mut state, &params, 1.0 / 60.0)),
        );
    }
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
