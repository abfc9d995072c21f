//! The animated preview of a stimulus (`preview.png`).

use std::io::BufWriter;
use std::path::Path;

use crate::BakeError;
use crate::error::io_err;

/// Writes an animated PNG of the frames (downscaled by a box filter to at most `max_px` wide).
pub fn write_preview(
    path: &Path,
    frames: &[Vec<u8>],
    width: u32,
    height: u32,
    fps: f64,
    max_px: u32,
) -> Result<(), BakeError> {
    let factor = width.div_ceil(max_px.max(1)).max(1);
    let (pw, ph) = ((width / factor).max(1), (height / factor).max(1));
    let file = std::fs::File::create(path).map_err(io_err(path))?;
    let png_err = |e: png::EncodingError| BakeError::Io {
        file: path.to_path_buf(),
        reason: e.to_string(),
    };
    let mut encoder = png::Encoder::new(BufWriter::new(file), pw, ph);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    encoder
        .set_animated(frames.len() as u32, 0)
        .map_err(png_err)?;
    let delay_ms = (1000.0 / fps).round().clamp(1.0, 65535.0) as u16;
    encoder.set_frame_delay(delay_ms, 1000).map_err(png_err)?;
    let mut writer = encoder.write_header().map_err(png_err)?;
    for rgba in frames {
        let mut small = Vec::with_capacity((pw * ph * 4) as usize);
        for y in 0..ph {
            for x in 0..pw {
                let mut sum = [0u32; 4];
                for dy in 0..factor {
                    for dx in 0..factor {
                        let k = (((y * factor + dy) * width + x * factor + dx) * 4) as usize;
                        for c in 0..4 {
                            sum[c] += u32::from(rgba[k + c]);
                        }
                    }
                }
                let n = factor * factor;
                small.extend(sum.map(|s| ((s + n / 2) / n) as u8));
            }
        }
        writer.write_image_data(&small).map_err(png_err)?;
    }
    writer.finish().map_err(png_err)?;
    Ok(())
}
