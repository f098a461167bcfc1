//! Pictures in, person masks out:
//!
//! - [`image_input`]: a picture's size checked from its header before decoding, its
//!   EXIF orientation applied, a mask file's encodings (0/255, 0/1, alpha) read;
//! - [`exif`]: the focal length a phone records (35 mm equivalent, or the focal
//!   length and the sensor's resolution);
//! - background subtraction against a plate ([`subtract_background`]) and, without
//!   one, the background flooded from the image border ([`segment_person`]).
//!
//! Masks are `[H·W]` bytes, 255 the person; photos `[H·W·3]` RGB.

pub mod exif;
mod flood;
pub mod image_input;
mod plate;
mod regions;
#[cfg(test)]
mod tests;

pub use flood::{BORDER_PX, Compression, SMOOTH_STEP, segment_person};
pub use plate::{
    DEFAULT_THRESHOLD, MIN_JOIN_THRESHOLD, join_threshold, subtract_background, subtract_background_joined,
};
