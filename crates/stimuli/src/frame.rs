//! Reading one baked frame (`DIR/<id>/frame-NNNN.png`) back: the app's decode, kept here with
//! the format it reads so that it builds without a window system (the fuzz targets use it).

use std::io::{BufRead, Cursor, Seek};
use std::path::Path;

/// Decodes a frame file held in memory to 8-bit RGBA (`width × height × 4` bytes) and checks
/// that it has the size its stimulus entry states. `name` (the file's path) starts every error.
pub fn decode_frame(bytes: &[u8], width: u32, height: u32, name: &str) -> Result<Vec<u8>, String> {
    let reader = image::ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| format!("{name}: {e}"))?;
    decode(reader, width, height, name)
}

/// [`decode_frame`] on a file, read as it decodes (a large file is not read whole first).
pub fn read_frame(path: &Path, width: u32, height: u32) -> Result<Vec<u8>, String> {
    let name = path.display().to_string();
    let reader = image::ImageReader::open(path)
        .and_then(image::ImageReader::with_guessed_format)
        .map_err(|e| format!("{name}: {e}"))?;
    decode(reader, width, height, &name)
}

fn decode<R: BufRead + Seek>(
    mut reader: image::ImageReader<R>,
    width: u32,
    height: u32,
    name: &str,
) -> Result<Vec<u8>, String> {
    // The decoder refuses a frame larger than the entry states from its header, before
    // decoding it; the default allocation cap (512 MiB) stays.
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(width);
    limits.max_image_height = Some(height);
    reader.limits(limits);
    let image = reader
        .decode()
        .map_err(|e| format!("{name}: {e}"))?
        .to_rgba8();
    if image.width() != width || image.height() != height {
        return Err(format!(
            "{name}: {}×{} pixels, but stimulus.json says {width}×{height}",
            image.width(),
            image.height(),
        ));
    }
    Ok(image.into_raw())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png(width: u32, height: u32) -> Vec<u8> {
        let mut bytes = Vec::new();
        image::RgbaImage::from_pixel(width, height, image::Rgba([10, 20, 30, 255]))
            .write_to(&mut Cursor::new(&mut bytes), image::ImageFormat::Png)
            .expect("png");
        bytes
    }

    #[test]
    fn a_frame_of_the_stated_size_decodes_to_rgba() {
        let rgba = decode_frame(&png(4, 3), 4, 3, "f.png").expect("fits");
        assert_eq!(rgba.len(), 4 * 3 * 4);
        assert_eq!(&rgba[..4], &[10, 20, 30, 255]);
    }

    #[test]
    fn a_frame_of_another_size_is_refused_naming_the_file() {
        for (w, h) in [(5, 3), (4, 4), (3, 3), (4, 2)] {
            let err = decode_frame(&png(w, h), 4, 3, "S1/frame-0000.png").expect_err("size");
            assert!(err.starts_with("S1/frame-0000.png: "), "{err}");
        }
    }

    #[test]
    fn a_frame_larger_than_stated_is_refused_from_its_header() {
        // A PNG header declaring 100 000 × 100 000 pixels (40 GB of RGBA) and no image data:
        // refused by the size limit before any pixel buffer is allocated.
        let mut bytes = png(1, 1);
        bytes[16..20].copy_from_slice(&100_000u32.to_be_bytes());
        bytes[20..24].copy_from_slice(&100_000u32.to_be_bytes());
        let err = decode_frame(&bytes, 4, 3, "f.png").expect_err("too large");
        assert!(err.starts_with("f.png: "), "{err}");
    }

    #[test]
    fn garbage_and_truncated_frames_are_errors() {
        let good = png(4, 3);
        for bytes in [&b""[..], b"not a png", &good[..good.len() / 2], &good[..8]] {
            let err = decode_frame(bytes, 4, 3, "f.png").expect_err("bad");
            assert!(err.starts_with("f.png: "), "{err}");
        }
    }

    #[test]
    fn a_missing_file_is_an_error_naming_it() {
        let err = read_frame(Path::new("/nonexistent/frame-0000.png"), 4, 3).expect_err("none");
        assert!(err.contains("/nonexistent/frame-0000.png"), "{err}");
    }
}
