//! A baked frame as the app decodes it: `lacelab_stimuli::decode_frame`. The first four bytes
//! are the width and height its stimulus entry states (each little-endian u16, taken modulo
//! 1024, plus 1), the rest is the file. A frame that decodes has exactly that size.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((size, file)) = data.split_first_chunk::<4>() else {
        return;
    };
    let width = 1 + u32::from(u16::from_le_bytes([size[0], size[1]])) % 1024;
    let height = 1 + u32::from(u16::from_le_bytes([size[2], size[3]])) % 1024;
    if let Ok(rgba) = lacelab_stimuli::decode_frame(file, width, height, "frame-0000.png") {
        assert_eq!(rgba.len(), width as usize * height as usize * 4);
    }
});
