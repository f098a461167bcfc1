//! Pictures in memory, as a user gives them (a file's bytes and the name messages
//! call it by), and the masks read from them: a mask file, a photo segmented
//! automatically, or a photo against its background plate. Every error names the
//! picture.

use crate::warning::Warning;
use anyhow::{Context, Result, bail};
use bodyshape_features::contour::{KeptBody, MaskError, kept_body};
use bodyshape_segment::image_input::{self, ImageInputError, MAX_FILE_BYTES, MaskReading};
use bodyshape_segment::{self as segment, Compression};
use bodyshape_synth::Camera;
use std::path::Path;

/// A picture's encoded bytes (PNG or JPEG) and the name errors and warnings call it
/// by (a file's path as given, or an upload's field name).
#[derive(Clone, Debug, PartialEq)]
pub struct Picture {
    pub name: String,
    pub bytes: Vec<u8>,
}

impl Picture {
    /// The picture in memory under `name`.
    pub fn from_bytes(name: impl Into<String>, bytes: Vec<u8>) -> Self {
        Self { name: name.into(), bytes }
    }

    /// The file at `path`, refused before reading where it is missing or over
    /// [`MAX_FILE_BYTES`].
    pub fn read(path: &Path) -> Result<Self> {
        let name = path.display().to_string();
        if !path.is_file() {
            bail!("{name}: no such file");
        }
        let size = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        if size > MAX_FILE_BYTES as u64 {
            bail!("{name}: {size} bytes, over the limit of {MAX_FILE_BYTES} for a picture");
        }
        let bytes = std::fs::read(path).with_context(|| format!("cannot read {name}"))?;
        Ok(Self { name, bytes })
    }

    /// How the picture was stored, from its first bytes (JPEG is lossy); lossless
    /// where it has fewer than three.
    pub fn compression(&self) -> Compression {
        if self.bytes.len() < 3 { Compression::Lossless } else { Compression::of_file_bytes(&self.bytes[..3]) }
    }

    /// Its size as shown (px, after the EXIF orientation), from the header alone.
    pub fn shown_dimensions(&self) -> Result<(u32, u32)> {
        image_input::shown_dimensions(&self.bytes).with_context(|| self.name.clone())
    }

    /// The focal length (px) its EXIF tags give for its stored size, if any.
    pub fn exif_focal_px(&self) -> Option<f64> {
        let tags = bodyshape_segment::exif::focal_tags(&self.bytes)?;
        let (w, h) = image::ImageReader::new(std::io::Cursor::new(&self.bytes))
            .with_guessed_format()
            .ok()?
            .into_dimensions()
            .ok()?;
        tags.focal_px(w, h)
    }

    /// The decoded picture, after checking from its header alone that it is
    /// `camera`'s size (so a huge or wrong-sized picture is refused before any pixel
    /// memory is allocated); `view` names the camera in the error.
    pub fn decode(&self, view: &str, camera: &Camera) -> Result<image::DynamicImage> {
        let name = &self.name;
        if self.bytes.len() > MAX_FILE_BYTES {
            bail!("{name}: {} bytes, over the limit of {MAX_FILE_BYTES} for a picture", self.bytes.len());
        }
        image_input::decode_checked(&self.bytes, camera.width, camera.height).map_err(|e| match e {
            ImageInputError::WrongSize { got_w, got_h, .. } => anyhow::anyhow!(
                "{name} is {got_w}×{got_h} pixels, but camera '{view}' is {}×{}",
                camera.width,
                camera.height
            ),
            other => anyhow::anyhow!("{name}: {other}"),
        })
    }
}

/// PNG bytes of a `w × h` image of `color` pixels.
pub fn png(data: &[u8], w: u32, h: u32, color: image::ExtendedColorType) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    image::ImageEncoder::write_image(image::codecs::png::PngEncoder::new(&mut bytes), data, w, h, color)?;
    Ok(bytes)
}

/// Where [`read_mask_or_segment`]'s mask came from.
#[derive(Clone, Debug, PartialEq)]
pub enum MaskSource {
    /// The picture is a mask; with what the user should be told about reading it.
    Mask(Option<Warning>),
    /// The picture is a photo and the person was segmented from it: how many people
    /// were found and whose outline was taken.
    Segmented { people: usize, method: crate::people::MaskMethod },
}

/// The mask `picture` holds for `camera` ([`image_input::mask_grey`]), its one
/// person kept ([`kept_body`]); also what the user should be told about reading it.
pub fn read_mask(picture: &Picture, view: &str, camera: &Camera) -> Result<(Vec<u8>, Option<Warning>)> {
    let img = picture.decode(view, camera)?;
    let (grey, reading) = image_input::mask_grey(&img);
    let kept =
        kept_body(&grey, camera.width, camera.height).with_context(|| format!("{} ({view} mask)", picture.name))?;
    let note = mask_note(picture, reading, &kept);
    Ok((kept.mask, note))
}

/// How the mask `picture` was read and what was left out around the person, if
/// anything.
fn mask_note(picture: &Picture, reading: MaskReading, kept: &KeptBody) -> Option<Warning> {
    let notes: Vec<String> = reading.note().map(str::to_string).into_iter().chain(kept.note()).collect();
    (!notes.is_empty()).then(|| Warning::MaskRead { picture: picture.name.clone(), notes: notes.join("; ") })
}

/// The mask `picture` holds, or, when it is a photo, the person segmented from it
/// ([`crate::people::person_in_photo`]: person `person` as numbered left to right
/// from 1, else the tallest whole one; the flood's background seeded outside
/// `person_box` too, where given: [`crate::cameras::person_box`]); the source says
/// which.
pub fn read_mask_or_segment(
    picture: &Picture,
    view: &str,
    camera: &Camera,
    person_box: Option<(usize, usize, usize, usize)>,
    person: Option<usize>,
) -> Result<(Vec<u8>, MaskSource)> {
    let img = picture.decode(view, camera)?;
    let (grey, reading) = image_input::mask_grey(&img);
    let (w, h) = (camera.width, camera.height);
    match kept_body(&grey, w, h) {
        Err(MaskError::NotAMask { .. }) => {
            let rgb = img.to_rgb8();
            let found = crate::people::person_in_photo(rgb.as_raw(), w, h, person_box, picture.compression(), person)
                .with_context(|| format!("{} ({view} photo)", picture.name))?;
            Ok((found.mask, MaskSource::Segmented { people: found.people, method: found.method }))
        }
        other => {
            let kept = other.with_context(|| format!("{} ({view} mask)", picture.name))?;
            let note = mask_note(picture, reading, &kept);
            Ok((kept.mask, MaskSource::Mask(note)))
        }
    }
}

/// The person's mask in `photo` by background subtraction against `plate`
/// ([`segment::subtract_background`]), then the mask checks, and what to tell the
/// user: regions left out beside the person, or the fallback taken. A mask split in
/// two, or with a part left out (skin close to the background's colour along a line
/// cuts off an arm), is subtracted again with low-contrast pixels joined to the
/// person ([`segment::subtract_background_joined`]), kept where that leaves less out.
pub fn mask_from_photo(
    photo: &Picture,
    plate: &Picture,
    view: &str,
    camera: &Camera,
) -> Result<(Vec<u8>, Option<Warning>)> {
    let p = photo.decode(view, camera)?.to_rgb8();
    let q = plate.decode(view, camera)?.to_rgb8();
    let (w, h) = p.dimensions();
    let threshold = segment::DEFAULT_THRESHOLD;
    let raw = segment::subtract_background(p.as_raw(), q.as_raw(), w, h, threshold)
        .with_context(|| format!("{} against {}", photo.name, plate.name))?;
    let context = || format!("{} against the plate {} ({view} view)", photo.name, plate.name);
    let plain = kept_body(&raw, w, h);
    let left_out = |k: &KeptBody| k.notable_left_out_px.iter().sum::<usize>();
    let split = match &plain {
        Err(MaskError::TwoBodies { .. }) => true,
        Ok(k) => left_out(k) > 0,
        Err(_) => false,
    };
    if split {
        let join = segment::join_threshold(p.as_raw(), q.as_raw(), w, h, threshold);
        let joined =
            segment::subtract_background_joined(p.as_raw(), q.as_raw(), w, h, threshold, join).with_context(context)?;
        if let Ok(j) = kept_body(&joined, w, h)
            && plain.as_ref().map_or(true, |k| left_out(&j) < left_out(k))
        {
            let note = Warning::PlateJoined {
                picture: photo.name.clone(),
                view: view.to_string(),
                join,
                threshold,
                note: j.note(),
            };
            return Ok((j.mask, Some(note)));
        }
    }
    let kept = plain.with_context(context)?;
    let note = kept.note().map(|notes| Warning::MaskRead { picture: photo.name.clone(), notes });
    Ok((kept.mask, note))
}
