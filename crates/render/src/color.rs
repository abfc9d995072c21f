//! Linear radiance to display bytes: one exposure, one named tone map, sRGB encoding — the
//! same for both render paths: each returns linear radiance and the frame is encoded here.

use glam::DVec3;
use serde::{Deserialize, Serialize};

/// The tone map applied after exposure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ToneMap {
    /// Narkowicz's 2015 fit of the ACES filmic curve: x(2.51x+0.03)/(x(2.43x+0.59)+0.14).
    #[default]
    Aces,
    /// Reinhard's x/(1+x).
    Reinhard,
    /// No curve: exposure, clamp to [0, 1], sRGB (for measurements and tests).
    Clamp,
}

impl ToneMap {
    pub fn name(self) -> &'static str {
        match self {
            ToneMap::Aces => "aces",
            ToneMap::Reinhard => "reinhard",
            ToneMap::Clamp => "clamp",
        }
    }

    /// The curve on one channel, input ≥ 0, output in [0, 1].
    pub fn apply(self, x: f64) -> f64 {
        let x = x.max(0.0);
        let y = match self {
            // Above 1e6 the curve is at its limit 2.51/2.43 > 1 (clamped below); the formula
            // itself would overflow to ∞/∞ for huge inputs such as the sun disc.
            ToneMap::Aces if x > 1e6 => 1.0,
            ToneMap::Aces => x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14),
            ToneMap::Reinhard => x / (1.0 + x),
            ToneMap::Clamp => x,
        };
        y.clamp(0.0, 1.0)
    }
}

/// Exposure and tone map: display value = srgb(tone_map(exposure · L)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Display {
    /// Multiplier on linear radiance before the tone map (1/(W·m⁻²·sr⁻¹) in the scene's units).
    pub exposure: f64,
    pub tone_map: ToneMap,
}

impl Default for Display {
    fn default() -> Self {
        Self {
            exposure: 1.0,
            tone_map: ToneMap::Aces,
        }
    }
}

/// The sRGB transfer function (IEC 61966-2-1) of a value in [0, 1].
pub fn srgb_encode(c: f64) -> f64 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// Inverse of [`srgb_encode`].
pub fn srgb_decode(v: f64) -> f64 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.040_45 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

impl Display {
    /// Linear RGB radiance → 8-bit sRGB.
    pub fn to_srgb8(&self, rgb: DVec3) -> [u8; 3] {
        let map = |c: f64| {
            let v = srgb_encode(self.tone_map.apply(self.exposure * c));
            (v * 255.0 + 0.5).floor().clamp(0.0, 255.0) as u8
        };
        [map(rgb.x), map(rgb.y), map(rgb.z)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_round_trips_and_matches_the_standard_points() {
        for i in 0..=1000 {
            let c = i as f64 / 1000.0;
            assert!((srgb_decode(srgb_encode(c)) - c).abs() < 1e-12);
        }
        // 18 % grey encodes to 0.4613 (118/255), white to 1, the linear segment's end to 0.04045.
        assert!((srgb_encode(0.18) - 0.461_356).abs() < 1e-5);
        assert!((srgb_encode(1.0) - 1.0).abs() < 1e-12);
        assert!((srgb_encode(0.003_130_8) - 0.040_45).abs() < 1e-5);
    }

    #[test]
    fn tone_maps_are_monotone_bounded_and_finite() {
        for tm in [ToneMap::Aces, ToneMap::Reinhard, ToneMap::Clamp] {
            let mut last = -1.0;
            for i in 0..2000 {
                let x = (i as f64 * 0.01).powi(2);
                let y = tm.apply(x);
                assert!(y.is_finite() && (0.0..=1.0).contains(&y));
                assert!(y >= last, "{tm:?} not monotone at {x}");
                last = y;
            }
            assert_eq!(tm.apply(f64::INFINITY.min(1e300)), 1.0);
            assert_eq!(tm.apply(-5.0), 0.0);
        }
        // Reinhard: 1 ↦ 1/2; ACES fit: 0.18 ↦ 0.2676 (from the formula by hand).
        assert!((ToneMap::Reinhard.apply(1.0) - 0.5).abs() < 1e-15);
        let aces = 0.18 * (2.51 * 0.18 + 0.03) / (0.18 * (2.43 * 0.18 + 0.59) + 0.14);
        assert!((ToneMap::Aces.apply(0.18) - aces).abs() < 1e-15);
    }
}
