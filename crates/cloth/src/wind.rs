//! A breeze through an open window: smooth, seeded, time-varying, with gusts.
//!
//! The velocity is `direction · mean · envelope(x) · max(0, 1 + gust · g(x, t))`, where g is a
//! normalised sum of a few sinusoidal gust modes with seeded frequencies and phases that travel
//! with the mean flow (so neighbouring parts of the curtain are hit a little later), and the
//! envelope is 1 in front of the window opening and falls smoothly to 0 over `spread_m` beside
//! it. Everything is a pure function of (x, t) and the seed: the same seed gives the same field.

use glam::DVec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Number of gust modes summed.
const N_MODES: usize = 4;

/// The window opening the breeze comes through, as a rectangle in x (width) and y (height).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowOpening {
    pub x_min_m: f64,
    pub x_max_m: f64,
    pub y_min_m: f64,
    pub y_max_m: f64,
    /// How far beside the opening the jet fades to nothing, m.
    pub spread_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct GustMode {
    angular_frequency: f64,
    phase: f64,
    /// Lateral wave number (rad/m) along x, so gusts are not uniform across the curtain.
    lateral_wavenumber: f64,
}

/// A seeded wind field.
#[derive(Debug, Clone, PartialEq)]
pub struct Wind {
    /// Unit direction of the mean flow.
    pub direction: DVec3,
    /// Mean speed, m/s.
    pub mean_m_s: f64,
    /// Gust strength relative to the mean (0 = steady; 0.5 = ±50 % swings).
    pub gust_fraction: f64,
    /// The opening; `None` blows everywhere.
    pub window: Option<WindowOpening>,
    modes: [GustMode; N_MODES],
}

impl Wind {
    /// A wind field with gust modes drawn from `seed`; `gust_period_s` is the typical time
    /// between gusts (mode periods are drawn in 0.5…2 × this).
    pub fn new(
        direction: DVec3,
        mean_m_s: f64,
        gust_fraction: f64,
        gust_period_s: f64,
        window: Option<WindowOpening>,
        seed: u64,
    ) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let modes = std::array::from_fn(|_| {
            let period = gust_period_s * rng.random_range(0.5..2.0);
            GustMode {
                angular_frequency: std::f64::consts::TAU / period,
                phase: rng.random_range(0.0..std::f64::consts::TAU),
                lateral_wavenumber: rng.random_range(-3.0..3.0),
            }
        });
        Self {
            direction: direction.normalize_or_zero(),
            mean_m_s,
            gust_fraction,
            window,
            modes,
        }
    }

    /// Wind velocity at point `x` and time `t_s`, m/s.
    pub fn velocity(&self, x: DVec3, t_s: f64) -> DVec3 {
        let envelope = match &self.window {
            Some(w) => {
                smooth_band(x.x, w.x_min_m, w.x_max_m, w.spread_m)
                    * smooth_band(x.y, w.y_min_m, w.y_max_m, w.spread_m)
            }
            None => 1.0,
        };
        if envelope == 0.0 || self.mean_m_s == 0.0 {
            return DVec3::ZERO;
        }
        // Gusts travel with the mean flow: retard the phase by the travel time along it.
        let travel_s = x.dot(self.direction) / self.mean_m_s.max(0.1);
        let sum: f64 = self
            .modes
            .iter()
            .map(|m| {
                (m.angular_frequency * (t_s - travel_s) + m.lateral_wavenumber * x.x + m.phase)
                    .sin()
            })
            .sum();
        // Normalise so g has unit amplitude scale (each mode ±1/√N).
        let g = sum / (N_MODES as f64).sqrt();
        let factor = (1.0 + self.gust_fraction * g).max(0.0);
        self.direction * (self.mean_m_s * envelope * factor)
    }
}

/// 1 inside [lo, hi], falling to 0 with a smoothstep over `spread` outside.
fn smooth_band(x: f64, lo: f64, hi: f64, spread: f64) -> f64 {
    let outside = if x < lo {
        lo - x
    } else if x > hi {
        x - hi
    } else {
        return 1.0;
    };
    if spread <= 0.0 {
        return 0.0;
    }
    let t = (1.0 - outside / spread).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_gives_same_field_and_other_seed_differs() {
        let a = Wind::new(DVec3::Z, 2.0, 0.5, 3.0, None, 7);
        let b = Wind::new(DVec3::Z, 2.0, 0.5, 3.0, None, 7);
        let c = Wind::new(DVec3::Z, 2.0, 0.5, 3.0, None, 8);
        let x = DVec3::new(0.3, 1.0, 0.1);
        assert_eq!(a.velocity(x, 1.7), b.velocity(x, 1.7));
        assert_ne!(a.velocity(x, 1.7), c.velocity(x, 1.7));
    }

    #[test]
    fn field_is_smooth_in_time_and_never_reverses() {
        let w = Wind::new(DVec3::Z, 3.0, 1.0, 2.0, None, 1);
        let x = DVec3::new(0.5, 1.0, 0.0);
        let mut previous = w.velocity(x, 0.0);
        for k in 1..10_000 {
            let v = w.velocity(x, k as f64 * 1e-3);
            assert!(v.z >= 0.0);
            // |dv/dt| ≤ mean·gust·Σ ω/√N: with periods ≥ 1 s that is < 3·1·4·2π/2 ≈ 38 m/s².
            assert!((v - previous).length() < 38.0 * 1e-3, "jump at {k}");
            previous = v;
        }
    }

    #[test]
    fn envelope_is_full_in_the_opening_and_zero_far_beside_it() {
        let window = WindowOpening {
            x_min_m: 0.0,
            x_max_m: 1.0,
            y_min_m: 1.0,
            y_max_m: 2.0,
            spread_m: 0.2,
        };
        let w = Wind::new(DVec3::Z, 2.0, 0.0, 3.0, Some(window), 1);
        assert_eq!(w.velocity(DVec3::new(0.5, 1.5, 0.0), 0.3).z, 2.0);
        assert_eq!(w.velocity(DVec3::new(1.3, 1.5, 0.0), 0.3).z, 0.0);
        let edge = w.velocity(DVec3::new(1.1, 1.5, 0.0), 0.3).z;
        assert!(edge > 0.0 && edge < 2.0);
    }
}
