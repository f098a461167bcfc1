//! The focal length of a phone or camera picture from its EXIF metadata (JPEG APP1
//! segment, TIFF layout), in pixels of the picture: `FocalLengthIn35mmFilm` scaled by
//! the picture's diagonal over the 35 mm frame's (43.27 mm), else `FocalLength` (mm)
//! times `FocalPlaneXResolution` (px per unit of `FocalPlaneResolutionUnit`).

/// Diagonal of the 36 × 24 mm frame (mm).
const FULL_FRAME_DIAGONAL_MM: f64 = 43.266_615;

/// The EXIF tags that set the focal length.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FocalTags {
    pub focal_length_mm: Option<f64>,
    pub focal_length_35mm: Option<f64>,
    /// Focal-plane resolution (px per unit) and the unit (mm).
    pub focal_plane_px_per_unit: Option<f64>,
    pub focal_plane_unit_mm: Option<f64>,
}

impl FocalTags {
    /// Focal length (px) for a `width × height` picture, if the tags give one.
    pub fn focal_px(&self, width: u32, height: u32) -> Option<f64> {
        let diagonal = (width as f64).hypot(height as f64);
        if let Some(f35) = self.focal_length_35mm.filter(|f| *f > 0.0) {
            return Some(f35 * diagonal / FULL_FRAME_DIAGONAL_MM);
        }
        match (self.focal_length_mm, self.focal_plane_px_per_unit, self.focal_plane_unit_mm) {
            (Some(f), Some(r), Some(u)) if f > 0.0 && r > 0.0 && u > 0.0 => Some(f * r / u),
            _ => None,
        }
    }
}

/// A little- or big-endian TIFF block.
struct Tiff<'a> {
    data: &'a [u8],
    little: bool,
}

impl Tiff<'_> {
    fn u16(&self, at: usize) -> Option<u16> {
        let b = self.data.get(at..at + 2)?;
        Some(if self.little { u16::from_le_bytes([b[0], b[1]]) } else { u16::from_be_bytes([b[0], b[1]]) })
    }
    fn u32(&self, at: usize) -> Option<u32> {
        let b = self.data.get(at..at + 4)?;
        let a = [b[0], b[1], b[2], b[3]];
        Some(if self.little { u32::from_le_bytes(a) } else { u32::from_be_bytes(a) })
    }
    /// The entries `(tag, type, count, value-or-offset position)` of the IFD at `at`.
    fn entries(&self, at: usize) -> Vec<(u16, u16, u32, usize)> {
        let Some(n) = self.u16(at) else { return Vec::new() };
        (0..n.min(512) as usize)
            .filter_map(|i| {
                let e = at + 2 + 12 * i;
                Some((self.u16(e)?, self.u16(e + 2)?, self.u32(e + 4)?, e + 8))
            })
            .collect()
    }
    /// A numeric value: SHORT (3), LONG (4) or RATIONAL (5, at an offset).
    fn number(&self, kind: u16, value_at: usize) -> Option<f64> {
        match kind {
            3 => self.u16(value_at).map(f64::from),
            4 => self.u32(value_at).map(f64::from),
            5 => {
                let at = self.u32(value_at)? as usize;
                let (n, d) = (self.u32(at)?, self.u32(at + 4)?);
                (d != 0).then(|| n as f64 / d as f64)
            }
            _ => None,
        }
    }
}

/// The focal tags of a JPEG file's EXIF block (None: not a JPEG, or no EXIF).
pub fn focal_tags(jpeg: &[u8]) -> Option<FocalTags> {
    if jpeg.get(0..2)? != [0xFF, 0xD8] {
        return None;
    }
    let mut at = 2;
    while at + 4 <= jpeg.len() && jpeg[at] == 0xFF {
        let marker = jpeg[at + 1];
        let len = u16::from_be_bytes([jpeg[at + 2], jpeg[at + 3]]) as usize;
        if marker == 0xDA || len < 2 {
            return None; // start of scan: no EXIF before the image data
        }
        let body = jpeg.get(at + 4..at + 2 + len)?;
        if marker == 0xE1 && body.starts_with(b"Exif\0\0") {
            return parse_tiff(&body[6..]);
        }
        at += 2 + len;
    }
    None
}

/// The focal tags of a TIFF block (the EXIF payload).
fn parse_tiff(data: &[u8]) -> Option<FocalTags> {
    let little = match data.get(0..2)? {
        b"II" => true,
        b"MM" => false,
        _ => return None,
    };
    let t = Tiff { data, little };
    if t.u16(2)? != 42 {
        return None;
    }
    let ifd0 = t.u32(4)? as usize;
    let exif = t.entries(ifd0).into_iter().find(|e| e.0 == 0x8769).and_then(|e| t.u32(e.3))? as usize;
    let mut tags = FocalTags::default();
    for (tag, kind, _count, value_at) in t.entries(exif) {
        let v = t.number(kind, value_at);
        match tag {
            0x920A => tags.focal_length_mm = v,
            0xA405 => tags.focal_length_35mm = v,
            0xA20E => tags.focal_plane_px_per_unit = v,
            0xA210 => {
                tags.focal_plane_unit_mm = match v.map(|u| u as u32) {
                    Some(2) => Some(25.4), // inch
                    Some(3) => Some(10.0), // centimetre
                    Some(4) => Some(1.0),  // millimetre
                    _ => None,
                }
            }
            _ => {}
        }
    }
    Some(tags)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A JPEG header with one EXIF APP1 segment holding FocalLength 4.25 mm (rational)
    /// and FocalLengthIn35mmFilm 26 mm, in the given byte order.
    fn jpeg_with_exif(little: bool) -> Vec<u8> {
        let w16 = |v: u16| if little { v.to_le_bytes() } else { v.to_be_bytes() };
        let w32 = |v: u32| if little { v.to_le_bytes() } else { v.to_be_bytes() };
        let mut t = Vec::new();
        t.extend_from_slice(if little { b"II" } else { b"MM" });
        t.extend_from_slice(&w16(42));
        t.extend_from_slice(&w32(8)); // IFD0 at 8
        // IFD0: one entry, ExifIFD pointer → 26.
        t.extend_from_slice(&w16(1));
        t.extend_from_slice(&w16(0x8769));
        t.extend_from_slice(&w16(4));
        t.extend_from_slice(&w32(1));
        t.extend_from_slice(&w32(26));
        t.extend_from_slice(&w32(0));
        assert_eq!(t.len(), 26);
        // Exif IFD: FocalLength (RATIONAL at 56), FocalLengthIn35mmFilm (SHORT).
        t.extend_from_slice(&w16(2));
        t.extend_from_slice(&w16(0x920A));
        t.extend_from_slice(&w16(5));
        t.extend_from_slice(&w32(1));
        t.extend_from_slice(&w32(56));
        t.extend_from_slice(&w16(0xA405));
        t.extend_from_slice(&w16(3));
        t.extend_from_slice(&w32(1));
        t.extend_from_slice(&w16(26));
        t.extend_from_slice(&w16(0));
        t.extend_from_slice(&w32(0));
        assert_eq!(t.len(), 56);
        t.extend_from_slice(&w32(425));
        t.extend_from_slice(&w32(100));
        let mut j = vec![0xFF, 0xD8, 0xFF, 0xE1];
        j.extend_from_slice(&((t.len() + 8) as u16).to_be_bytes());
        j.extend_from_slice(b"Exif\0\0");
        j.extend_from_slice(&t);
        j.extend_from_slice(&[0xFF, 0xDA, 0x00, 0x02]);
        j
    }

    #[test]
    fn reads_the_focal_length_in_both_byte_orders() {
        for little in [true, false] {
            let tags = focal_tags(&jpeg_with_exif(little)).expect("exif");
            assert_eq!(tags.focal_length_mm, Some(4.25));
            assert_eq!(tags.focal_length_35mm, Some(26.0));
            // 4032 × 3024 (diagonal 5040 px): 26 mm equivalent → 3028.6 px.
            let f = tags.focal_px(4032, 3024).expect("focal");
            assert!((f - 26.0 * 5040.0 / FULL_FRAME_DIAGONAL_MM).abs() < 1e-9, "{f}");
        }
        assert_eq!(focal_tags(b"\\x89PNG"), None);
        assert_eq!(focal_tags(&[0xFF, 0xD8, 0xFF, 0xDA, 0, 2]), None);
        let mut truncated = jpeg_with_exif(true);
        truncated.truncate(30);
        assert!(focal_tags(&truncated).is_none_or(|t| t.focal_px(100, 100).is_none()));
    }
}
