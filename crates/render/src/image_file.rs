//! Decoding the renderer's input images (sky maps, pattern tiles) under a size cap that the
//! decoder checks against the header, before it allocates or decodes any pixel.

/// Decodes `bytes` (any format the `image` crate is built with: Radiance `.hdr`, PNG) if the
/// image is at most `max_width` × `max_height` pixels.
pub(crate) fn decode_capped(
    bytes: &[u8],
    max_width: u32,
    max_height: u32,
) -> Result<image::DynamicImage, image::ImageError> {
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes)).with_guessed_format()?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(max_width);
    limits.max_image_height = Some(max_height);
    reader.limits(limits);
    reader.decode()
}
