//! Validation figures per preset: `cargo run --release -p lacelab-cloth --example report`.
#![allow(clippy::print_stdout)]

use lacelab_cloth::Preset;
use lacelab_cloth::validation::{
    CANTILEVER_EXACT_DEG, cantilever_chord_angle_deg, chain_swing, hanging_stretch_m,
};

fn main() {
    for preset in Preset::ALL {
        for (lc, exact) in CANTILEVER_EXACT_DEG
            .iter()
            .filter(|(lc, _)| [1.5, 2.0, 3.0].contains(lc))
        {
            let t = std::time::Instant::now();
            let (a, n) = cantilever_chord_angle_deg(*lc, preset);
            println!(
                "{preset} cantilever l/c={lc}: {a:.3}° (exact {exact}°, err {:+.3}°, {n} along, {:.2} s)",
                a - exact,
                t.elapsed().as_secs_f64()
            );
        }
        for (y, tethers) in [(20.0, false), (1.0e4, false), (1.0e4, true)] {
            let (m, e) = hanging_stretch_m(y, tethers, preset);
            println!(
                "{preset} hanging stretch Y={y} tethers={tethers}: {:.4} mm exact {:.4} mm (residual {:+.4} mm)",
                m * 1e3,
                e * 1e3,
                (m - e) * 1e3
            );
        }
        for n in [21, 41] {
            let s1 = chain_swing(1, n, preset);
            let s2 = chain_swing(2, n, preset);
            println!(
                "{preset} chain n={n}: f1 {:.4} Hz (exact {:.4}), f2/f1 {:.4} (exact 2.2954), log dec mode1 {:.4} mode2 {:.4}",
                s1.frequency_hz,
                s1.exact_hz,
                s2.frequency_hz / s1.frequency_hz,
                s1.log_decrement,
                s2.log_decrement
            );
        }
    }
}
