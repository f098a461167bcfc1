//! Pictures as users give them: PNG or JPEG bytes, checked from the header alone
//! against the camera's size before any pixel memory is allocated.

use std::io::Cursor;

/// Largest file accepted (bytes): a 16384² RGB PNG compresses to far less.
pub const MAX_FILE_BYTES: usize = 512 << 20;

/// Why bytes are not a usable picture for a view.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ImageInputError {
    #[error("the file is empty")]
    Empty,
    #[error("the file is {0} bytes, over the limit of {MAX_FILE_BYTES}")]
    TooLarge(usize),
    #[error("not a readable PNG or JPEG image ({0})")]
    Unreadable(String),
    #[error("the image is {got_w}×{got_h} pixels, but the camera is {want_w}×{want_h}")]
    WrongSize { got_w: u32, got_h: u32, want_w: u32, want_h: u32 },
}

/// Decodes `bytes` once its header says it is `width × height`.
pub fn decode_checked(bytes: &[u8], width: u32, height: u32) -> Result<image::DynamicImage, ImageInputError> {
    if bytes.is_empty() {
        return Err(ImageInputError::Empty);
    }
    if bytes.len() > MAX_FILE_BYTES {
        return Err(ImageInputError::TooLarge(bytes.len()));
    }
    let unreadable = |e: image::ImageError| ImageInputError::Unreadable(e.to_string());
    let reader = || image::ImageReader::new(Cursor::new(bytes)).with_guessed_format();
    let (w, h) =
        reader().map_err(|e| ImageInputError::Unreadable(e.to_string()))?.into_dimensions().map_err(unreadable)?;
    if (w, h) != (width, height) {
        return Err(ImageInputError::WrongSize { got_w: w, got_h: h, want_w: width, want_h: height });
    }
    let mut r = reader().map_err(|e| ImageInputError::Unreadable(e.to_string()))?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(width);
    limits.max_image_height = Some(height);
    limits.max_alloc = Some(16 * width as u64 * height as u64 + (64 << 20));
    r.limits(limits);
    r.decode().map_err(unreadable)
}

/// The user's mask in `bytes` (> 127 is body) after the mask checks of
/// [`crate::contour::body_mask`].
pub fn mask_from_bytes(bytes: &[u8], width: u32, height: u32) -> Result<Vec<u8>, String> {
    let img = decode_checked(bytes, width, height).map_err(|e| e.to_string())?;
    let grey = img.to_luma8();
    crate::contour::body_mask(grey.as_raw(), width, height).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_empty_junk_and_wrong_sizes_before_decoding() {
        assert_eq!(decode_checked(b"", 4, 4), Err(ImageInputError::Empty));
        assert!(matches!(decode_checked(b"not an image", 4, 4), Err(ImageInputError::Unreadable(_))));
        let mut png = Vec::new();
        image::DynamicImage::new_luma8(5, 3)
            .write_to(&mut Cursor::new(&mut png), image::ImageFormat::Png)
            .expect("encode");
        assert_eq!(
            decode_checked(&png, 4, 4),
            Err(ImageInputError::WrongSize { got_w: 5, got_h: 3, want_w: 4, want_h: 4 })
        );
        assert_eq!(decode_checked(&png, 5, 3).expect("decodes").width(), 5);
    }
}
