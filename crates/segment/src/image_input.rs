//! Pictures as users give them: PNG or JPEG bytes, checked from the header alone
//! against the camera's size before any pixel memory is allocated.

use image::ImageDecoder;
use image::metadata::Orientation;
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

/// The size `(width, height)` (px) of the picture in `bytes` as it is shown: its
/// stored size, turned by a quarter where its EXIF orientation says so (a phone's
/// portrait photo is often stored landscape with orientation 6 or 8). From the
/// header alone.
pub fn shown_dimensions(bytes: &[u8]) -> Result<(u32, u32), ImageInputError> {
    Ok(stored_size_and_orientation(bytes)?.0)
}

/// The shown size (as [`shown_dimensions`]) and the orientation to apply.
fn stored_size_and_orientation(bytes: &[u8]) -> Result<((u32, u32), Orientation), ImageInputError> {
    if bytes.is_empty() {
        return Err(ImageInputError::Empty);
    }
    if bytes.len() > MAX_FILE_BYTES {
        return Err(ImageInputError::TooLarge(bytes.len()));
    }
    let unreadable = |e: image::ImageError| ImageInputError::Unreadable(e.to_string());
    let reader = image::ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| ImageInputError::Unreadable(e.to_string()))?;
    let mut decoder = reader.into_decoder().map_err(unreadable)?;
    let (w, h) = decoder.dimensions();
    // A malformed EXIF block is no reason to refuse the pixels: shown as stored.
    let orientation = decoder.orientation().unwrap_or(Orientation::NoTransforms);
    let turned = matches!(
        orientation,
        Orientation::Rotate90 | Orientation::Rotate270 | Orientation::Rotate90FlipH | Orientation::Rotate270FlipH
    );
    Ok((if turned { (h, w) } else { (w, h) }, orientation))
}

/// Decodes `bytes` once its header says it is `width × height` as shown, and
/// returns its pixels as shown (its EXIF orientation applied, as image viewers and
/// OpenCV's `imread` do).
pub fn decode_checked(bytes: &[u8], width: u32, height: u32) -> Result<image::DynamicImage, ImageInputError> {
    let ((w, h), orientation) = stored_size_and_orientation(bytes)?;
    if (w, h) != (width, height) {
        return Err(ImageInputError::WrongSize { got_w: w, got_h: h, want_w: width, want_h: height });
    }
    let unreadable = |e: image::ImageError| ImageInputError::Unreadable(e.to_string());
    let mut r = image::ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| ImageInputError::Unreadable(e.to_string()))?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(width.max(height));
    limits.max_image_height = Some(width.max(height));
    limits.max_alloc = Some(16 * width as u64 * height as u64 + (64 << 20));
    r.limits(limits);
    let mut image = r.decode().map_err(unreadable)?;
    image.apply_orientation(orientation);
    Ok(image)
}

/// How [`mask_grey`] read a picture's pixels as a mask's grey levels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MaskReading {
    /// Luminance, as CONVENTIONS.md says (> 127 is body).
    Luminance,
    /// Luminance times alpha: an image with transparency composited over black, so
    /// a white-on-transparent mask reads as body.
    Alpha,
    /// The alpha channel alone (> 127 is body): an image with transparency whose
    /// colours are not a mask — a segmenter's cut-out (the photo's colours inside the
    /// person), or black under an alpha-only mask.
    AlphaChannel,
    /// Every pixel 0 or 1: read as 0 and 255 (1 is body), the other common
    /// convention.
    ZeroOne,
}

impl MaskReading {
    /// What a user should be told about this reading, if anything.
    pub fn note(self) -> Option<&'static str> {
        match self {
            MaskReading::ZeroOne => {
                Some("its pixels are all 0 or 1: read as a 0/1 mask, 1 being body (masks are > 127 for body)")
            }
            MaskReading::AlphaChannel => Some(
                "it has transparency and its colours are not a mask (a cut-out?): its alpha channel was read as the mask, > 127 being body",
            ),
            MaskReading::Luminance | MaskReading::Alpha => None,
        }
    }
}

/// Fraction of `levels` in 32..224, neither clearly dark nor clearly light (the
/// measure of [`bodyshape_features::contour::body_mask`]'s photo check).
fn grey_fraction<'a>(levels: impl Iterator<Item = &'a u8>) -> f64 {
    let (mut grey, mut all) = (0usize, 0usize);
    for &g in levels {
        grey += usize::from((32..224).contains(&g));
        all += 1;
    }
    grey as f64 / all.max(1) as f64
}

/// The grey levels of an image with transparency (`la`: luminance, alpha): composited
/// over black ([`MaskReading::Alpha`]) when its opaque part is itself a mask (dark
/// and light only) that shows a body, else its alpha channel alone
/// ([`MaskReading::AlphaChannel`]) when that is a mask of a person (0 and 255 only,
/// not nearly the whole image); a photo with an alpha channel stays composited.
fn transparent_mask_grey(la: &image::GrayAlphaImage) -> (Vec<u8>, MaskReading) {
    let composite: Vec<u8> = la.pixels().map(|p| ((p.0[0] as u32 * p.0[1] as u32 + 127) / 255) as u8).collect();
    let alpha: Vec<u8> = la.pixels().map(|p| p.0[1]).collect();
    let opaque_lum: Vec<u8> = la.pixels().filter(|p| p.0[1] > 127).map(|p| p.0[0]).collect();
    let colours_are_a_mask = grey_fraction(opaque_lum.iter()) <= bodyshape_features::contour::GREY_FRACTION_MAX
        && composite.iter().any(|&g| g > 127);
    let alpha_is_a_mask = grey_fraction(alpha.iter()) <= bodyshape_features::contour::GREY_FRACTION_MAX
        && (opaque_lum.len() as f64) < bodyshape_features::contour::BODY_FRACTION_MAX * alpha.len() as f64;
    if colours_are_a_mask || !alpha_is_a_mask {
        (composite, MaskReading::Alpha)
    } else {
        (alpha, MaskReading::AlphaChannel)
    }
}

/// A mask picture's grey levels, `width × height` row-major, one byte a pixel (> 127 is
/// body): luminance; where it has transparency, composited over black or, when its
/// colours are not a mask (a cut-out), its alpha channel (`transparent_mask_grey`);
/// and scaled by 255 when every pixel is 0 or 1.
pub fn mask_grey(img: &image::DynamicImage) -> (Vec<u8>, MaskReading) {
    let (mut grey, mut reading) = if img.color().has_alpha() {
        let la = img.to_luma_alpha8();
        if la.pixels().any(|p| p.0[1] < 255) {
            transparent_mask_grey(&la)
        } else {
            (la.pixels().map(|p| p.0[0]).collect(), MaskReading::Luminance)
        }
    } else {
        (img.to_luma8().into_raw(), MaskReading::Luminance)
    };
    if grey.iter().all(|&g| g <= 1) && grey.contains(&1) {
        grey.iter_mut().for_each(|g| *g *= 255);
        reading = MaskReading::ZeroOne;
    }
    (grey, reading)
}

/// The user's mask in `bytes` (> 127 is body, read by [`mask_grey`]) after the mask
/// checks of [`bodyshape_features::contour::body_mask`].
pub fn mask_from_bytes(bytes: &[u8], width: u32, height: u32) -> Result<Vec<u8>, String> {
    let img = decode_checked(bytes, width, height).map_err(|e| e.to_string())?;
    let (grey, _) = mask_grey(&img);
    bodyshape_features::contour::body_mask(&grey, width, height).map_err(|e| e.to_string())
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

    /// A JPEG of `stored` carrying an EXIF block with orientation tag `orientation`.
    fn jpeg_with_orientation(stored: &image::GrayImage, orientation: u16) -> Vec<u8> {
        use image::ImageEncoder;
        // TIFF, little-endian: one IFD holding Orientation (0x0112), SHORT, count 1.
        let mut exif = b"II*\0\x08\0\0\0\x01\0\x12\x01\x03\0\x01\0\0\0".to_vec();
        exif.extend_from_slice(&u32::from(orientation).to_le_bytes());
        exif.extend_from_slice(&[0; 4]);
        let mut jpeg = Vec::new();
        let mut encoder = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 95);
        encoder.set_exif_metadata(exif).expect("jpeg takes exif");
        encoder
            .write_image(stored.as_raw(), stored.width(), stored.height(), image::ExtendedColorType::L8)
            .expect("encode");
        jpeg
    }

    #[test]
    fn pictures_are_read_as_shown_by_their_exif_orientation() {
        // Stored 32 × 16 with its top half white; orientation 6 shows it turned a
        // quarter clockwise: 16 × 32, the white half on the right.
        let stored = image::GrayImage::from_fn(32, 16, |_, j| image::Luma([if j < 8 { 255 } else { 0 }]));
        let turned = jpeg_with_orientation(&stored, 6);
        assert_eq!(shown_dimensions(&turned), Ok((16, 32)));
        assert_eq!(
            decode_checked(&turned, 32, 16),
            Err(ImageInputError::WrongSize { got_w: 16, got_h: 32, want_w: 32, want_h: 16 })
        );
        let shown = decode_checked(&turned, 16, 32).expect("decodes").to_luma8();
        assert_eq!(shown.dimensions(), (16, 32));
        assert!(shown.get_pixel(13, 16).0[0] > 200 && shown.get_pixel(2, 16).0[0] < 55);
        // Orientation 1 (and 3, half round) keeps the stored size.
        assert_eq!(shown_dimensions(&jpeg_with_orientation(&stored, 1)), Ok((32, 16)));
        let half_round = decode_checked(&jpeg_with_orientation(&stored, 3), 32, 16).expect("decodes").to_luma8();
        assert!(half_round.get_pixel(16, 13).0[0] > 200 && half_round.get_pixel(16, 2).0[0] < 55);
    }

    #[test]
    fn masks_read_through_alpha_and_as_zero_one() {
        let body = |i: u32, j: u32| (1..3).contains(&i) && (1..3).contains(&j);
        let alpha_only =
            image::RgbaImage::from_fn(4, 4, |i, j| image::Rgba([255, 255, 255, if body(i, j) { 255 } else { 0 }]));
        let (grey, reading) = mask_grey(&image::DynamicImage::ImageRgba8(alpha_only));
        assert_eq!(reading, MaskReading::Alpha);
        assert_eq!(grey.iter().filter(|&&g| g > 127).count(), 4);
        assert!(
            grey.chunks(4)
                .enumerate()
                .all(|(j, row)| row.iter().enumerate().all(|(i, &g)| (g > 127) == body(i as u32, j as u32)))
        );
        let opaque = image::RgbaImage::from_fn(4, 4, |i, j| {
            let v = if body(i, j) { 255 } else { 0 };
            image::Rgba([v, v, v, 255])
        });
        let (grey, reading) = mask_grey(&image::DynamicImage::ImageRgba8(opaque));
        assert_eq!((reading, grey.iter().filter(|&&g| g > 127).count()), (MaskReading::Luminance, 4));
        let zero_one = image::GrayImage::from_fn(4, 4, |i, j| image::Luma([body(i, j) as u8]));
        let (grey, reading) = mask_grey(&image::DynamicImage::ImageLuma8(zero_one));
        assert_eq!(reading, MaskReading::ZeroOne);
        assert_eq!(grey.iter().filter(|&&g| g == 255).count(), 4);
        assert!(reading.note().is_some());
        let empty = image::GrayImage::new(4, 4);
        assert_eq!(mask_grey(&image::DynamicImage::ImageLuma8(empty)).1, MaskReading::Luminance);
    }

    #[test]
    fn cut_outs_and_alpha_only_masks_read_by_their_alpha() {
        let body = |i: u32, j: u32| (6..14).contains(&i) && (4..16).contains(&j);
        let alpha = |i: u32, j: u32| if body(i, j) { 255 } else { 0 };
        let reads_the_body = |grey: &[u8]| {
            grey.chunks(20)
                .enumerate()
                .all(|(j, row)| row.iter().enumerate().all(|(i, &g)| (g > 127) == body(i as u32, j as u32)))
        };
        // A segmenter's cut-out: the photo's colours (mid greys) inside the person.
        let cut_out = image::RgbaImage::from_fn(20, 20, |i, j| {
            let v = (40 + 8 * i + 2 * j) as u8;
            image::Rgba([v, v / 2, v, alpha(i, j)])
        });
        let (grey, reading) = mask_grey(&image::DynamicImage::ImageRgba8(cut_out));
        assert_eq!(reading, MaskReading::AlphaChannel);
        assert!(reads_the_body(&grey));
        assert!(reading.note().is_some_and(|n| n.contains("alpha channel")));
        // Black everywhere, the body in alpha alone.
        let black = image::RgbaImage::from_fn(20, 20, |i, j| image::Rgba([0, 0, 0, alpha(i, j)]));
        let (grey, reading) = mask_grey(&image::DynamicImage::ImageRgba8(black));
        assert_eq!(reading, MaskReading::AlphaChannel);
        assert!(reads_the_body(&grey));
        // A white body on opaque black inside a transparent frame: the colours are the
        // mask, not the alpha (which would take the black too).
        let framed = image::RgbaImage::from_fn(20, 20, |i, j| {
            let v = if body(i, j) { 255 } else { 0 };
            image::Rgba([v, v, v, if (2..18).contains(&i) && (2..18).contains(&j) { 255 } else { 0 }])
        });
        let (grey, reading) = mask_grey(&image::DynamicImage::ImageRgba8(framed));
        assert_eq!(reading, MaskReading::Alpha);
        assert!(reads_the_body(&grey));
        // A photo whose alpha is opaque but for a corner stays a photo (composited).
        let photo = image::RgbaImage::from_fn(20, 20, |i, j| {
            let v = (40 + 8 * i + 2 * j) as u8;
            image::Rgba([v, v, v, if i + j == 0 { 0 } else { 255 }])
        });
        let (grey, reading) = mask_grey(&image::DynamicImage::ImageRgba8(photo));
        assert_eq!(reading, MaskReading::Alpha);
        assert!(grey_fraction(grey.iter()) > bodyshape_features::contour::GREY_FRACTION_MAX);
        let empty = image::GrayImage::new(4, 4);
        assert_eq!(mask_grey(&image::DynamicImage::ImageLuma8(empty)).1, MaskReading::Luminance);
    }
}
