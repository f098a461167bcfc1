//! The image-to-mask path: PNG/JPEG bytes for a 64×96 camera, header check, decode,
//! luminance, the mask checks. A mask that passes is binary and the camera's size.
#![no_main]
use bodyshape_fuzz as _;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(mask) = bodyshape_segment::image_input::mask_from_bytes(data, 64, 96) {
        assert_eq!(mask.len(), 64 * 96);
        assert!(mask.iter().all(|&p| p == 0 || p == 255));
    }
});
