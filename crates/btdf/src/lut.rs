//! The woven BTDF baked into a 2D table for real-time rendering (the paper's Fig. 6).
//!
//! # Why 2D is exact in the variables
//!
//! Every [`WovenModel`] depends on a transmission pair (wi, wo) only through the incidence
//! |cosθi| and the angle θ between the straight-through direction −wi and wo
//! ([`WovenModel::eval_incidence_and_angle`]). A table over (θi, θ) therefore holds the whole 4D
//! BTDF; the only error is interpolation (and, in the PNG, 16-bit quantisation).
//!
//! # Layout
//!
//! `size × size` texels (the resolution N is the knob), row-major, rows = incidence, columns =
//! scattering angle; each texel holds **ln f**, the natural log of the BTDF in 1/sr, floored at
//! `log_floor` = ln(max f) − 30.
//!
//! - Row j (y axis) is θi = 90°·j/(N−1): linear in the incidence angle, j = 0 normal incidence.
//! - Column k (x axis) is t = k/(N−1) ∈ [0, 1] with the warp s = w·sinh(t·A), A = asinh(1/w),
//!   where s = sin(θ/2) = |wi + wo|/2 (docs/reference-values.md, "LUT variables": HG's natural
//!   variable, its denominator is (1−g)² + 4g·s²) and w = `lobe_width` = (1−g)/(2√g) of the
//!   narrowest forward lobe of the fabric (1 if none): the lobe's core gets as many columns as
//!   its tail, and ln f of an HG lobe, −3 ln cosh(tA) + const, is smooth in t.
//! - Lookup: θi = acos|wi.z|, s = |wi + wo|/2, t = asinh(s/w)/A; bilinear in (t, θi) on ln f,
//!   then exp. Non-transmission pairs are 0 (the BTDF has no reflection part).
//!
//! # Files
//!
//! - Raw (`.f32`/`.bin`), little-endian: a 32-byte header — magic `LLUT`, u32 version (1), u32
//!   width (columns), u32 height (rows), f64 lobe_width, f32 log_floor, u32 value encoding
//!   (0 = ln f, f in 1/sr) — then width·height f32 texels, row-major (row 0 = θi 0°).
//! - PNG: 16-bit grayscale, width = columns, height = rows, row 0 at the top; texel
//!   q ∈ 0..=65535 stands for ln f = log_min + q/65535·(log_max − log_min). A tEXt chunk with
//!   keyword `lacelab-lut` holds `version=1 lobe_width=… log_min=… log_max=… log_floor=…`
//!   (space separated).
//!
//! # Accuracy
//!
//! [`measure_lut_error`] compares a LUT with the analytic model over seeded random directions,
//! either uniform over both hemispheres or [`DirectionSet::CurtainScene`], the directions a
//! curtain scene uses (defined there).

use std::f64::consts::{FRAC_PI_2, PI};
use std::io::Cursor;
use std::path::{Path, PathBuf};

use glam::DVec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::hg::{G_MAX, one_minus_cos};
use crate::woven::{WovenModel, is_transmission};

/// Dynamic range kept below the table's maximum, in nats (e^−30 ≈ 1e-13).
const LOG_RANGE: f64 = 30.0;
const MAGIC: &[u8; 4] = b"LLUT";
const VERSION: u32 = 1;
const HEADER_BYTES: usize = 32;
const PNG_KEYWORD: &str = "lacelab-lut";
/// Largest accepted resolution (a 8192² f32 table is 256 MiB).
pub const MAX_LUT_SIZE: usize = 8192;

/// Baking, reading or writing a LUT failed.
#[derive(Debug, thiserror::Error)]
pub enum LutError {
    /// The requested resolution is unusable.
    #[error("LUT size {size} is out of range: expected 2..={max}")]
    BadSize { size: usize, max: usize },
    /// The model has no positive finite value to store (all zero, or NaN/∞ somewhere).
    #[error("the model cannot be baked: {reason}")]
    BadModel { reason: String },
    /// The file could not be read or written.
    #[error("{file}: {source}")]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file is not a LUT this code wrote, or is damaged; `field` names the part.
    #[error("{file}: bad LUT file, field `{field}`: {reason}")]
    BadFile {
        file: PathBuf,
        field: &'static str,
        reason: String,
    },
}

/// A baked woven BTDF (see the module doc for the layout).
#[derive(Debug, Clone, PartialEq)]
pub struct BtdfLut {
    /// Columns (scattering-angle axis).
    pub width: usize,
    /// Rows (incidence axis).
    pub height: usize,
    /// w of the column warp s = w·sinh(t·asinh(1/w)).
    pub lobe_width: f64,
    /// Texels at or below this are "below the table's range" (ln f).
    pub log_floor: f32,
    /// ln f per texel, row-major, `width * height` entries.
    pub log_values: Vec<f32>,
}

/// (1−g)/(2√g) of the narrowest forward lobe with a positive weight, in [1e-6, 1]; 1 if none.
pub fn lobe_width(model: &WovenModel) -> f64 {
    let p = &model.params;
    [(p.k_d, p.g_diff), (p.k_s, p.g_spec)]
        .into_iter()
        .filter(|(k, g)| *k > 0.0 && *g > 0.0)
        .map(|(_, g)| {
            let g = g.min(G_MAX);
            ((1.0 - g) / (2.0 * g.sqrt())).clamp(1e-6, 1.0)
        })
        .fold(1.0, f64::min)
}

impl BtdfLut {
    /// Bakes `model` into a `size × size` table.
    pub fn bake(model: &WovenModel, size: usize) -> Result<Self, LutError> {
        if !(2..=MAX_LUT_SIZE).contains(&size) {
            return Err(LutError::BadSize {
                size,
                max: MAX_LUT_SIZE,
            });
        }
        let w = lobe_width(model);
        let a = (1.0 / w).asinh();
        let mut values = Vec::with_capacity(size * size);
        for j in 0..size {
            let theta_i = FRAC_PI_2 * j as f64 / (size - 1) as f64;
            let mu_i = theta_i.cos();
            for k in 0..size {
                let t = k as f64 / (size - 1) as f64;
                let s = (w * (t * a).sinh()).min(1.0);
                let f = model.eval_incidence_and_angle(mu_i, 2.0 * s * s);
                if !f.is_finite() || f < 0.0 {
                    return Err(LutError::BadModel {
                        reason: format!("f = {f} at θi = {:.3}°, s = {s}", theta_i.to_degrees()),
                    });
                }
                values.push(f);
            }
        }
        let f_max = values.iter().copied().fold(0.0, f64::max);
        if f_max <= 0.0 {
            return Err(LutError::BadModel {
                reason: "the BTDF is zero everywhere".into(),
            });
        }
        let floor = f_max.ln() - LOG_RANGE;
        Ok(Self {
            width: size,
            height: size,
            lobe_width: w,
            log_floor: floor as f32,
            log_values: values
                .into_iter()
                .map(|f| if f > 0.0 { f.ln().max(floor) } else { floor } as f32)
                .collect(),
        })
    }

    /// Texel coordinates (x, y) ∈ [0, width−1] × [0, height−1] of a transmission pair.
    fn coordinates(&self, wi: DVec3, wo: DVec3) -> (f64, f64) {
        let theta_i = wi.z.abs().min(1.0).acos();
        let s = (0.5 * one_minus_cos(wi, wo)).sqrt();
        // asinh(x) = ln(x + √(x²+1)), exact enough for x ≥ 0 and cheaper than std's
        // sign-symmetric form.
        let asinh = |x: f64| (x + (x * x + 1.0).sqrt()).ln();
        let t = asinh(s / self.lobe_width) / asinh(1.0 / self.lobe_width);
        (
            t.clamp(0.0, 1.0) * (self.width - 1) as f64,
            (theta_i / FRAC_PI_2).clamp(0.0, 1.0) * (self.height - 1) as f64,
        )
    }

    /// The BTDF in 1/sr read from the table (bilinear on ln f); 0 for non-transmission pairs.
    pub fn eval(&self, wi: DVec3, wo: DVec3) -> f64 {
        if !is_transmission(wi, wo) {
            return 0.0;
        }
        let (x, y) = self.coordinates(wi, wo);
        let (i, fx) = split(x, self.width);
        let (j, fy) = split(y, self.height);
        let at = |i: usize, j: usize| f64::from(self.log_values[j * self.width + i]);
        let top = at(i, j) * (1.0 - fx) + at(i + 1, j) * fx;
        let bottom = at(i, j + 1) * (1.0 - fx) + at(i + 1, j + 1) * fx;
        (top * (1.0 - fy) + bottom * fy).exp()
    }

    /// The raw little-endian file (header + f32 texels, see the module doc).
    pub fn to_raw_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(HEADER_BYTES + 4 * self.log_values.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&VERSION.to_le_bytes());
        out.extend_from_slice(&(self.width as u32).to_le_bytes());
        out.extend_from_slice(&(self.height as u32).to_le_bytes());
        out.extend_from_slice(&self.lobe_width.to_le_bytes());
        out.extend_from_slice(&self.log_floor.to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        for v in &self.log_values {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out
    }

    /// Parses a raw file; `file` names it in errors.
    pub fn from_raw_bytes(bytes: &[u8], file: &Path) -> Result<Self, LutError> {
        let bad = |field: &'static str, reason: String| LutError::BadFile {
            file: file.to_path_buf(),
            field,
            reason,
        };
        if bytes.len() < HEADER_BYTES {
            return Err(bad(
                "header",
                format!("{} bytes, a header needs {HEADER_BYTES}", bytes.len()),
            ));
        }
        let u32_at =
            |o: usize| u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
        if &bytes[0..4] != MAGIC {
            return Err(bad(
                "magic",
                format!("{:?}, expected \"LLUT\"", &bytes[0..4]),
            ));
        }
        if u32_at(4) != VERSION {
            return Err(bad("version", format!("{}, expected {VERSION}", u32_at(4))));
        }
        let (width, height) = (u32_at(8) as usize, u32_at(12) as usize);
        check_dims(width, height).map_err(|reason| bad("width/height", reason))?;
        let mut w8 = [0u8; 8];
        w8.copy_from_slice(&bytes[16..24]);
        let lobe_width = f64::from_le_bytes(w8);
        check_lobe_width(lobe_width).map_err(|reason| bad("lobe_width", reason))?;
        let log_floor = f32::from_bits(u32_at(24));
        if !log_floor.is_finite() {
            return Err(bad(
                "log_floor",
                format!("{log_floor}, expected a finite ln f"),
            ));
        }
        if u32_at(28) != 0 {
            return Err(bad(
                "encoding",
                format!("{}, only 0 (ln f) is known", u32_at(28)),
            ));
        }
        let expected = HEADER_BYTES + 4 * width * height;
        if bytes.len() != expected {
            return Err(bad(
                "texels",
                format!(
                    "file has {} bytes, {width}×{height} needs {expected}",
                    bytes.len()
                ),
            ));
        }
        let log_values: Vec<f32> = bytes[HEADER_BYTES..]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if let Some(k) = log_values.iter().position(|v| !v.is_finite()) {
            return Err(bad("texels", format!("texel {k} is not finite")));
        }
        Ok(Self {
            width,
            height,
            lobe_width,
            log_floor,
            log_values,
        })
    }

    /// (log_min, log_max) of the stored values.
    fn log_range(&self) -> (f64, f64) {
        self.log_values
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(f64::from(*v)), hi.max(f64::from(*v)))
            })
    }

    /// The 16-bit grayscale PNG (see the module doc); `file` names the target in errors.
    pub fn to_png_bytes(&self, file: &Path) -> Result<Vec<u8>, LutError> {
        let (lo, hi) = self.log_range();
        let scale = if hi > lo { 65535.0 / (hi - lo) } else { 0.0 };
        let mut data = Vec::with_capacity(2 * self.log_values.len());
        for v in &self.log_values {
            let q = ((f64::from(*v) - lo) * scale).round().clamp(0.0, 65535.0) as u16;
            data.extend_from_slice(&q.to_be_bytes());
        }
        let png_error = |e: png::EncodingError| LutError::BadFile {
            file: file.to_path_buf(),
            field: "png",
            reason: e.to_string(),
        };
        let mut out = Vec::new();
        {
            let mut encoder = png::Encoder::new(&mut out, self.width as u32, self.height as u32);
            encoder.set_color(png::ColorType::Grayscale);
            encoder.set_depth(png::BitDepth::Sixteen);
            encoder
                .add_text_chunk(
                    PNG_KEYWORD.into(),
                    format!(
                        "version={VERSION} lobe_width={:e} log_min={:e} log_max={:e} \
                         log_floor={:e}",
                        self.lobe_width, lo, hi, self.log_floor
                    ),
                )
                .map_err(png_error)?;
            let mut writer = encoder.write_header().map_err(png_error)?;
            writer.write_image_data(&data).map_err(png_error)?;
            writer.finish().map_err(png_error)?;
        }
        Ok(out)
    }

    /// Parses a PNG written by [`BtdfLut::to_png_bytes`]; `file` names it in errors.
    pub fn from_png_bytes(bytes: &[u8], file: &Path) -> Result<Self, LutError> {
        let bad = |field: &'static str, reason: String| LutError::BadFile {
            file: file.to_path_buf(),
            field,
            reason,
        };
        let decoder = png::Decoder::new(Cursor::new(bytes));
        let mut reader = decoder.read_info().map_err(|e| bad("png", e.to_string()))?;
        let info = reader.info();
        let (width, height) = (info.width as usize, info.height as usize);
        if info.color_type != png::ColorType::Grayscale || info.bit_depth != png::BitDepth::Sixteen
        {
            return Err(bad(
                "png",
                format!(
                    "{:?} {:?}, expected 16-bit grayscale",
                    info.color_type, info.bit_depth
                ),
            ));
        }
        let text = info
            .uncompressed_latin1_text
            .iter()
            .find(|c| c.keyword == PNG_KEYWORD)
            .map(|c| c.text.clone())
            .ok_or_else(|| bad("tEXt", format!("no `{PNG_KEYWORD}` chunk")))?;
        let key = |name: &'static str| -> Result<f64, LutError> {
            text.split_whitespace()
                .find_map(|kv| kv.strip_prefix(name).and_then(|r| r.strip_prefix('=')))
                .ok_or_else(|| bad(name, format!("missing in `{text}`")))?
                .parse::<f64>()
                .map_err(|e| bad(name, e.to_string()))
        };
        if key("version")? != f64::from(VERSION) {
            return Err(bad("version", format!("in `{text}`, expected {VERSION}")));
        }
        let lobe_width = key("lobe_width")?;
        check_lobe_width(lobe_width).map_err(|reason| bad("lobe_width", reason))?;
        let (lo, hi) = (key("log_min")?, key("log_max")?);
        let log_floor = key("log_floor")?;
        // Texels and floor are f32: a range past f32 would read as infinite or NaN texels.
        let fits = |v: f64| v.is_finite() && v.abs() <= f64::from(f32::MAX);
        if !(fits(lo) && fits(hi) && hi >= lo) {
            return Err(bad("log_min/log_max", format!("{lo}, {hi}")));
        }
        if !fits(log_floor) {
            return Err(bad(
                "log_floor",
                format!("{log_floor}, expected a finite ln f"),
            ));
        }
        check_dims(width, height).map_err(|reason| bad("width/height", reason))?;
        let mut buf = vec![0u8; 2 * width * height];
        reader
            .next_frame(&mut buf)
            .map_err(|e| bad("png", e.to_string()))?;
        let step = (hi - lo) / 65535.0;
        Ok(Self {
            width,
            height,
            lobe_width,
            log_floor: log_floor as f32,
            log_values: buf
                .chunks_exact(2)
                .map(|c| (lo + f64::from(u16::from_be_bytes([c[0], c[1]])) * step) as f32)
                .collect(),
        })
    }

    /// Writes the table, as a 16-bit PNG when `path` ends in `.png`, raw f32 otherwise.
    pub fn write(&self, path: &Path) -> Result<(), LutError> {
        let bytes = if is_png(path) {
            self.to_png_bytes(path)?
        } else {
            self.to_raw_bytes()
        };
        std::fs::write(path, bytes).map_err(|source| LutError::Io {
            file: path.to_path_buf(),
            source,
        })
    }

    /// Reads a table written by [`BtdfLut::write`] (format by extension, as there).
    pub fn read(path: &Path) -> Result<Self, LutError> {
        let bytes = std::fs::read(path).map_err(|source| LutError::Io {
            file: path.to_path_buf(),
            source,
        })?;
        if is_png(path) {
            Self::from_png_bytes(&bytes, path)
        } else {
            Self::from_raw_bytes(&bytes, path)
        }
    }
}

fn is_png(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"))
}

fn check_dims(width: usize, height: usize) -> Result<(), String> {
    if (2..=MAX_LUT_SIZE).contains(&width) && (2..=MAX_LUT_SIZE).contains(&height) {
        Ok(())
    } else {
        Err(format!(
            "{width}×{height}, each must be in 2..={MAX_LUT_SIZE}"
        ))
    }
}

fn check_lobe_width(w: f64) -> Result<(), String> {
    if w.is_finite() && w > 0.0 && w <= 1.0 {
        Ok(())
    } else {
        Err(format!("{w}, expected a number in (0, 1]"))
    }
}

/// Integer cell and fraction for bilinear interpolation on an axis of `n` ≥ 2 texels.
fn split(x: f64, n: usize) -> (usize, f64) {
    let i = (x.floor().max(0.0) as usize).min(n - 2);
    (i, (x - i as f64).clamp(0.0, 1.0))
}

/// Which pairs of directions [`measure_lut_error`] draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DirectionSet {
    /// wi uniform (in solid angle) over the front hemisphere, wo uniform over the back one.
    Uniform,
    /// The directions a curtain scene uses: a curtain in a window, lit from outside (sun and
    /// sky), seen from inside the room by a camera 1.5–4 m away with a field of view of at most
    /// 60°, folds tilting the local normal by up to ±35°. Incidence θi ≤ 75° (beyond it the
    /// light barely reaches the room), viewing θo ≤ 65° (half the field of view plus the fold
    /// tilt), both uniform in solid angle within those cones, azimuths uniform.
    CurtainScene,
}

impl DirectionSet {
    /// (θi max, θo max) in degrees.
    pub fn max_angles_deg(self) -> (f64, f64) {
        match self {
            DirectionSet::Uniform => (90.0, 90.0),
            DirectionSet::CurtainScene => (75.0, 65.0),
        }
    }
}

/// Accuracy of a LUT against the analytic model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LutAccuracy {
    /// max |f_lut − f|/f over the compared directions.
    pub max_relative_error: f64,
    /// Mean of |f_lut − f|/f.
    pub mean_relative_error: f64,
    /// Directions compared.
    pub n_compared: usize,
    /// Directions skipped because f is below the table's range (f < e^{log_floor}·1e3, i.e.
    /// ≲ 1e-10 of the peak) — their absolute error is negligible, their relative error is not.
    pub n_below_range: usize,
    /// The pair with the largest relative error.
    pub worst_wi: DVec3,
    pub worst_wo: DVec3,
}

/// Compares `lut` with `model` over `n_directions` seeded random pairs from `set`.
pub fn measure_lut_error(
    model: &WovenModel,
    lut: &BtdfLut,
    set: DirectionSet,
    n_directions: usize,
    seed: u64,
) -> LutAccuracy {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (max_i, max_o) = set.max_angles_deg();
    let below = (f64::from(lut.log_floor)).exp() * 1e3;
    let mut acc = LutAccuracy {
        max_relative_error: 0.0,
        mean_relative_error: 0.0,
        n_compared: 0,
        n_below_range: 0,
        worst_wi: DVec3::Z,
        worst_wo: -DVec3::Z,
    };
    let mut sum = 0.0;
    for _ in 0..n_directions {
        let wi = uniform_in_cone(&mut rng, max_i, 1.0);
        let wo = uniform_in_cone(&mut rng, max_o, -1.0);
        let exact = model.eval(wi, wo);
        if exact < below {
            acc.n_below_range += 1;
            continue;
        }
        let err = (lut.eval(wi, wo) - exact).abs() / exact;
        sum += err;
        acc.n_compared += 1;
        if err > acc.max_relative_error {
            acc.max_relative_error = err;
            acc.worst_wi = wi;
            acc.worst_wo = wo;
        }
    }
    if acc.n_compared > 0 {
        acc.mean_relative_error = sum / acc.n_compared as f64;
    }
    acc
}

/// Uniform in solid angle within `max_deg` of the normal on the side `z_sign`.
fn uniform_in_cone(rng: &mut ChaCha8Rng, max_deg: f64, z_sign: f64) -> DVec3 {
    let cos_max = max_deg.to_radians().cos();
    let cos_theta = 1.0 - rng.random::<f64>() * (1.0 - cos_max);
    let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    let phi = 2.0 * PI * rng.random::<f64>();
    DVec3::new(
        sin_theta * phi.cos(),
        sin_theta * phi.sin(),
        z_sign * cos_theta,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::WovenBtdfParams;
    use crate::woven::{DirectModel, GapModel, PathLength, Side, direction_from_angles};

    fn fabric() -> WovenBtdfParams {
        WovenBtdfParams {
            gap_transmittance: 0.02,
            k_d: 0.3,
            k_s: 0.5,
            tau: 0.4,
            rho: 0.8,
            g_diff: 0.2,
            g_spec: 0.9,
        }
    }

    fn extended() -> WovenModel {
        WovenModel {
            params: fabric(),
            gap: GapModel::Occluded { aspect: 0.18 },
            path_length: PathLength::Secant,
            direct: DirectModel::None,
        }
    }

    #[test]
    fn texels_hold_the_model_at_grid_points() {
        let model = extended();
        let lut = BtdfLut::bake(&model, 17).expect("bake");
        // Row j, column 0 is straight-through at θi = 90°·j/16.
        for j in [0usize, 5, 12] {
            let theta_i = 90.0 * j as f64 / 16.0;
            let wi = direction_from_angles(theta_i, 30.0, Side::Front);
            let exact = model.eval(wi, -wi);
            let stored = f64::from(lut.log_values[j * 17]).exp();
            assert!((stored - exact).abs() < 1e-6 * exact, "{stored} vs {exact}");
            assert!((lut.eval(wi, -wi) - exact).abs() < 1e-6 * exact);
        }
        assert_eq!(lut.eval(DVec3::Z, DVec3::Z), 0.0);
    }

    #[test]
    fn model_depends_only_on_incidence_and_scattering_angle() {
        let model = extended();
        for (ti, pi, to, po) in [(10.0, 0.0, 40.0, 77.0), (60.0, 200.0, 5.0, 13.0)] {
            let wi = direction_from_angles(ti, pi, Side::Front);
            let wo = direction_from_angles(to, po, Side::Back);
            let via = model.eval_incidence_and_angle(wi.z, 1.0 + wi.dot(wo));
            assert!((model.eval(wi, wo) - via).abs() < 1e-12 * via);
        }
    }

    #[test]
    fn error_shrinks_with_resolution() {
        let model = extended();
        let mut last = f64::INFINITY;
        for size in [32, 64, 128, 256] {
            let lut = BtdfLut::bake(&model, size).expect("bake");
            let acc = measure_lut_error(&model, &lut, DirectionSet::CurtainScene, 4000, 1);
            assert!(acc.n_compared == 4000, "{acc:?}");
            assert!(acc.max_relative_error < last, "N {size}: {acc:?}");
            last = acc.max_relative_error;
        }
        // Bilinear interpolation is second order: 128 → 256 must gain at least ~3×.
        let e128 = measure_lut_error(
            &model,
            &BtdfLut::bake(&model, 128).expect("bake"),
            DirectionSet::CurtainScene,
            4000,
            1,
        );
        assert!(e128.max_relative_error > 2.5 * last, "{e128:?} vs {last}");
    }

    #[test]
    fn raw_file_round_trips_exactly() {
        let lut = BtdfLut::bake(&extended(), 33).expect("bake");
        let bytes = lut.to_raw_bytes();
        assert_eq!(bytes.len(), 32 + 4 * 33 * 33);
        let back = BtdfLut::from_raw_bytes(&bytes, Path::new("x.f32")).expect("parse");
        assert_eq!(back, lut);
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("lut.bin");
        lut.write(&path).expect("write");
        assert_eq!(BtdfLut::read(&path).expect("read"), lut);
    }

    #[test]
    fn png_round_trips_within_quantisation() {
        let lut = BtdfLut::bake(&extended(), 40).expect("bake");
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("lut.png");
        lut.write(&path).expect("write");
        let back = BtdfLut::read(&path).expect("read");
        assert_eq!((back.width, back.height), (40, 40));
        assert_eq!(back.lobe_width, lut.lobe_width);
        assert_eq!(back.log_floor, lut.log_floor);
        // The file's table is as accurate as the f32 one, up to quantisation.
        let model = extended();
        let set = DirectionSet::CurtainScene;
        let a = measure_lut_error(&model, &lut, set, 2000, 2);
        let b = measure_lut_error(&model, &back, set, 2000, 2);
        assert_eq!(b.n_compared, 2000);
        assert!(
            (a.max_relative_error - b.max_relative_error).abs() < 1e-3,
            "{a:?} {b:?}"
        );
        let (lo, hi) = lut.log_range();
        let half_step = 0.5 * (hi - lo) / 65535.0;
        for (a, b) in lut.log_values.iter().zip(&back.log_values) {
            assert!(
                (f64::from(*a) - f64::from(*b)).abs() <= half_step * 1.01 + 1e-5,
                "{a} vs {b}"
            );
        }
    }

    #[test]
    fn damaged_files_are_rejected_naming_the_field() {
        let lut = BtdfLut::bake(&extended(), 8).expect("bake");
        let file = Path::new("lut.f32");
        let mut bytes = lut.to_raw_bytes();
        bytes.pop();
        let err = BtdfLut::from_raw_bytes(&bytes, file).expect_err("short");
        assert!(
            matches!(
                err,
                LutError::BadFile {
                    field: "texels",
                    ..
                }
            ),
            "{err}"
        );
        let mut bytes = lut.to_raw_bytes();
        bytes[0] = b'X';
        let err = BtdfLut::from_raw_bytes(&bytes, file).expect_err("magic");
        assert!(err.to_string().contains("lut.f32") && err.to_string().contains("magic"));
        let mut bytes = lut.to_raw_bytes();
        bytes[8..12].copy_from_slice(&1u32.to_le_bytes());
        let err = BtdfLut::from_raw_bytes(&bytes, file).expect_err("width");
        assert!(
            matches!(
                err,
                LutError::BadFile {
                    field: "width/height",
                    ..
                }
            ),
            "{err}"
        );
        let err = BtdfLut::from_raw_bytes(&bytes[..10], file).expect_err("header");
        assert!(
            matches!(
                err,
                LutError::BadFile {
                    field: "header",
                    ..
                }
            ),
            "{err}"
        );
        let err = BtdfLut::from_png_bytes(b"not a png", Path::new("x.png")).expect_err("png");
        assert!(
            matches!(err, LutError::BadFile { field: "png", .. }),
            "{err}"
        );
    }

    /// A 2×2 LUT PNG whose `lacelab-lut` text is `text`.
    fn png_with_text(text: &str) -> Vec<u8> {
        let mut out = Vec::new();
        let mut encoder = png::Encoder::new(&mut out, 2, 2);
        encoder.set_color(png::ColorType::Grayscale);
        encoder.set_depth(png::BitDepth::Sixteen);
        encoder
            .add_text_chunk(PNG_KEYWORD.into(), text.into())
            .expect("text");
        let mut writer = encoder.write_header().expect("header");
        writer
            .write_image_data(&[0, 0, 0xff, 0xff, 0x80, 0, 0, 1])
            .expect("data");
        writer.finish().expect("finish");
        out
    }

    #[test]
    fn ranges_that_read_as_non_finite_texels_are_rejected() {
        let mut lut = BtdfLut::bake(&extended(), 4).expect("bake");
        lut.log_floor = f32::NAN;
        let err = BtdfLut::from_raw_bytes(&lut.to_raw_bytes(), Path::new("l.llut"))
            .expect_err("NaN floor");
        assert!(
            matches!(
                err,
                LutError::BadFile {
                    field: "log_floor",
                    ..
                }
            ),
            "{err}"
        );
        let png = lut.to_png_bytes(Path::new("l.png")).expect("png");
        let err = BtdfLut::from_png_bytes(&png, Path::new("l.png")).expect_err("NaN floor");
        assert!(
            matches!(
                err,
                LutError::BadFile {
                    field: "log_floor",
                    ..
                }
            ),
            "{err}"
        );
        let file = Path::new("l.png");
        let ok = png_with_text("version=1 lobe_width=0.5 log_min=-3 log_max=1 log_floor=-30");
        let back = BtdfLut::from_png_bytes(&ok, file).expect("in range");
        assert!(back.log_values.iter().all(|v| v.is_finite()));
        // Finite in f64, infinite (or NaN: 0 · ∞) once a texel is an f32.
        for (text, field) in [
            (
                "version=1 lobe_width=0.5 log_min=-1e300 log_max=1e300 log_floor=-30",
                "log_min/log_max",
            ),
            (
                "version=1 lobe_width=0.5 log_min=1e39 log_max=1e39 log_floor=-30",
                "log_min/log_max",
            ),
            (
                "version=1 lobe_width=0.5 log_min=-3 log_max=1 log_floor=-1e39",
                "log_floor",
            ),
        ] {
            let err = BtdfLut::from_png_bytes(&png_with_text(text), file).expect_err(text);
            assert!(
                matches!(err, LutError::BadFile { field: f, .. } if f == field),
                "{text}: {err}"
            );
        }
    }

    #[test]
    fn unbakeable_models_are_errors() {
        let err = BtdfLut::bake(&extended(), 1).expect_err("size");
        assert!(matches!(err, LutError::BadSize { size: 1, .. }));
        let dark = WovenModel::baseline(WovenBtdfParams {
            gap_transmittance: 0.0,
            k_d: 0.0,
            k_s: 0.0,
            ..fabric()
        });
        assert!(matches!(
            BtdfLut::bake(&dark, 8),
            Err(LutError::BadModel { .. })
        ));
        let nan = WovenModel::baseline(WovenBtdfParams {
            rho: f64::NAN,
            ..fabric()
        });
        assert!(matches!(
            BtdfLut::bake(&nan, 8),
            Err(LutError::BadModel { .. })
        ));
    }

    #[test]
    fn lobe_width_follows_the_narrowest_weighted_lobe() {
        let p = fabric();
        let w = lobe_width(&WovenModel::baseline(p));
        assert!((w - 0.1 / (2.0 * 0.9_f64.sqrt())).abs() < 1e-12);
        let no_spec = WovenBtdfParams { k_s: 0.0, ..p };
        let w = lobe_width(&WovenModel::baseline(no_spec));
        assert!((w - 0.8 / (2.0 * 0.2_f64.sqrt())).abs() < 1e-12);
    }
}
