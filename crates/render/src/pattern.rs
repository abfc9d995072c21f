//! Lace patterns: a periodic tile of yarn coverage c(u, v) ∈ [0, 1] (1 = yarn, 0 = hole) laid
//! over the curtain in material coordinates (metres along the fabric).
//!
//! Procedural motifs are fields whose highest values become holes; the threshold is solved so
//! that the tile's mean hole fraction is exactly the requested openness (to 1e-4), with an
//! anti-aliased edge one texel wide. A pattern image is read as grey levels (white = yarn).

use std::f64::consts::PI;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::RenderError;

/// Which procedural motif.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Motif {
    /// Six-petal rosettes with a centre eye, corner eyes and a fine net ground.
    Floral,
    /// A square net (voile/marquisette): the holes are the mesh.
    Net,
}

impl Motif {
    /// The motif a fabric's `[lace] pattern` name suggests: nets and voiles get [`Motif::Net`],
    /// everything else [`Motif::Floral`].
    pub fn for_pattern_name(name: &str) -> Self {
        let n = name.to_lowercase();
        if n.contains("net") || n.contains("voile") {
            Motif::Net
        } else {
            Motif::Floral
        }
    }
}

/// A coverage tile.
#[derive(Debug, Clone, PartialEq)]
pub struct LacePattern {
    /// Texels per side (square tile).
    pub size: usize,
    /// Side of the tile on the fabric, m.
    pub tile_m: f64,
    /// Yarn coverage per texel, row-major, in [0, 1], quantised to 8 bits (the GPU's texture
    /// format) so that both paths read identical values.
    pub coverage: Vec<u8>,
}

/// Texels per tile side of procedural patterns.
pub const PATTERN_TEXELS: usize = 256;

fn bump(r: f64, width: f64) -> f64 {
    let x = r / width;
    if x >= 1.0 { 0.0 } else { (1.0 - x * x).powi(2) }
}

fn motif_field(motif: Motif, x: f64, y: f64) -> f64 {
    // (x, y) in [0, 1)² over one tile.
    let (cx, cy) = (x - 0.5, y - 0.5);
    match motif {
        Motif::Floral => {
            let r = (cx * cx + cy * cy).sqrt();
            let theta = cy.atan2(cx);
            let petals = 0.5 * (1.0 + (6.0 * theta).cos());
            let petal = petals.powf(0.6) * bump((r - 0.24).abs(), 0.12);
            let eye = bump(r, 0.07);
            let corner = {
                let (dx, dy) = (cx.abs() - 0.5, cy.abs() - 0.5);
                bump((dx * dx + dy * dy).sqrt(), 0.13)
            };
            let net = 0.55
                * ((2.0 * PI * 10.0 * x).sin() * (2.0 * PI * 10.0 * y).sin())
                    .abs()
                    .powf(0.5);
            petal.max(eye).max(corner).max(net * (1.0 - bump(r, 0.4)))
        }
        Motif::Net => {
            let f = |t: f64| (PI * 6.0 * t).sin().abs();
            f(x).min(f(y))
        }
    }
}

impl LacePattern {
    /// A procedural tile with mean hole fraction `openness` ∈ [0, 1).
    pub fn procedural(motif: Motif, openness: f64, tile_m: f64) -> Result<Self, RenderError> {
        if !(0.0..1.0).contains(&openness) {
            return Err(RenderError::Invalid {
                field: "openness",
                reason: format!("{openness} is not in [0, 1)"),
            });
        }
        if !(tile_m > 0.0 && tile_m.is_finite()) {
            return Err(RenderError::Invalid {
                field: "pattern_tile_m",
                reason: format!("{tile_m} is not a positive length"),
            });
        }
        let n = PATTERN_TEXELS;
        let field: Vec<f64> = (0..n * n)
            .map(|k| {
                let (i, j) = (k % n, k / n);
                motif_field(
                    motif,
                    (i as f64 + 0.5) / n as f64,
                    (j as f64 + 0.5) / n as f64,
                )
            })
            .collect();
        // Soft edge: coverage = clamp(0.5 + (threshold − F)/ε); ε ≈ the field's change per
        // texel, so edges are anti-aliased over about one texel.
        let eps = 4.0 / n as f64;
        let coverage_of = |thr: f64| -> Vec<u8> {
            field
                .iter()
                .map(|f| {
                    let c = (0.5 + (thr - f) / eps).clamp(0.0, 1.0);
                    (c * 255.0).round() as u8
                })
                .collect()
        };
        let openness_of = |cov: &[u8]| {
            1.0 - cov.iter().map(|&c| f64::from(c)).sum::<f64>() / (255.0 * cov.len() as f64)
        };
        // Bisection on the threshold: openness falls as the threshold rises.
        let (mut lo, mut hi) = (-1.0, 2.0);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if openness_of(&coverage_of(mid)) > openness {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let coverage = coverage_of(0.5 * (lo + hi));
        Ok(Self {
            size: n,
            tile_m,
            coverage,
        })
    }

    /// Largest tile [`LacePattern::from_image`] reads, pixels per side (16 × the built-in
    /// motifs' [`PATTERN_TEXELS`]); checked from the image header before decoding.
    pub const MAX_SIDE: u32 = 4096;

    /// A tile read from a grey-level image (PNG or any format `image` reads): white = yarn,
    /// black = hole; the image must be square and at most [`LacePattern::MAX_SIDE`] pixels a
    /// side.
    pub fn from_image(path: &Path, tile_m: f64) -> Result<Self, RenderError> {
        let bad = |reason: String| RenderError::Input {
            file: path.to_path_buf(),
            reason,
        };
        let bytes = std::fs::read(path).map_err(|e| bad(format!("cannot read: {e}")))?;
        let image = crate::image_file::decode_capped(&bytes, Self::MAX_SIDE, Self::MAX_SIDE)
            .map_err(|e| {
                bad(format!(
                    "not a readable pattern image of at most {0}×{0} pixels: {e}",
                    Self::MAX_SIDE
                ))
            })?
            .to_luma8();
        let (w, h) = image.dimensions();
        if w != h || w < 2 {
            return Err(bad(format!(
                "a pattern tile must be square and at least 2×2, this is {w}×{h}"
            )));
        }
        Ok(Self {
            size: w as usize,
            tile_m,
            coverage: image.into_raw(),
        })
    }

    /// A fabric without holes.
    pub fn solid() -> Self {
        Self {
            size: 2,
            tile_m: 1.0,
            coverage: vec![255; 4],
        }
    }

    /// Mean hole fraction of the tile (1 − mean coverage).
    pub fn openness(&self) -> f64 {
        1.0 - self.coverage.iter().map(|&c| f64::from(c)).sum::<f64>()
            / (255.0 * self.coverage.len() as f64)
    }

    /// Coverage at material coordinates (m), bilinear and periodic — the rule of a repeating,
    /// linearly filtered texture with texel centres at (i + ½)/n.
    pub fn coverage_at(&self, u_m: f64, v_m: f64) -> f64 {
        let n = self.size as f64;
        let x = (u_m / self.tile_m).rem_euclid(1.0) * n - 0.5;
        let y = (v_m / self.tile_m).rem_euclid(1.0) * n - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let wrap = |i: f64| (i as i64).rem_euclid(self.size as i64) as usize;
        let t = |i: f64, j: f64| f64::from(self.coverage[wrap(j) * self.size + wrap(i)]) / 255.0;
        let top = t(x0, y0) * (1.0 - fx) + t(x0 + 1.0, y0) * fx;
        let bottom = t(x0, y0 + 1.0) * (1.0 - fx) + t(x0 + 1.0, y0 + 1.0) * fx;
        top * (1.0 - fy) + bottom * fy
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tile_past_the_size_cap_is_refused() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let path = tmp.path().join("big.png");
        let side = LacePattern::MAX_SIDE + 1;
        image::GrayImage::new(side, side).save(&path).expect("png");
        let err = LacePattern::from_image(&path, 0.06).expect_err("too large");
        assert!(err.to_string().contains("at most 4096×4096"), "{err}");
        image::GrayImage::new(4, 4).save(&path).expect("png");
        assert_eq!(LacePattern::from_image(&path, 0.06).expect("fits").size, 4);
    }

    #[test]
    fn procedural_tiles_have_the_requested_openness() {
        for motif in [Motif::Floral, Motif::Net] {
            for h in [0.0, 0.05, 0.15, 0.28, 0.42, 0.7, 0.95] {
                let p = LacePattern::procedural(motif, h, 0.08).expect("pattern");
                assert!(
                    (p.openness() - h).abs() < 2e-3,
                    "{motif:?} {h}: {}",
                    p.openness()
                );
                assert!(p.coverage.contains(&255) || h > 0.9);
            }
        }
    }

    #[test]
    fn holes_are_real_holes_not_a_uniform_grey() {
        let p = LacePattern::procedural(Motif::Floral, 0.28, 0.08).expect("pattern");
        let open = p.coverage.iter().filter(|&&c| c == 0).count() as f64 / p.coverage.len() as f64;
        let yarn =
            p.coverage.iter().filter(|&&c| c == 255).count() as f64 / p.coverage.len() as f64;
        assert!(open > 0.2 && yarn > 0.55, "open {open}, yarn {yarn}");
    }

    #[test]
    fn bilinear_lookup_is_periodic_and_hits_texel_centres() {
        let p = LacePattern::procedural(Motif::Floral, 0.3, 0.1).expect("pattern");
        let n = p.size as f64;
        let (i, j) = (37usize, 201usize);
        let (u, v) = ((i as f64 + 0.5) / n * 0.1, (j as f64 + 0.5) / n * 0.1);
        let c = f64::from(p.coverage[j * p.size + i]) / 255.0;
        assert!((p.coverage_at(u, v) - c).abs() < 1e-12);
        assert!((p.coverage_at(u + 0.3, v - 0.7) - c).abs() < 1e-9);
    }

    #[test]
    fn bad_openness_is_refused() {
        assert!(LacePattern::procedural(Motif::Net, 1.0, 0.1).is_err());
        assert!(LacePattern::procedural(Motif::Net, f64::NAN, 0.1).is_err());
        assert!(LacePattern::procedural(Motif::Net, 0.2, 0.0).is_err());
    }
}
