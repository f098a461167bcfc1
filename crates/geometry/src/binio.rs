//! A little-endian binary container for model files: a magic tag, a version, then
//! typed fields read back with bounds checks, so a truncated or foreign file is a
//! clear error instead of a panic.

/// Gzip-compresses model bytes (best compression).
pub fn gzip(bytes: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut gz = flate2::write::GzEncoder::new(Vec::with_capacity(bytes.len() / 2), flate2::Compression::best());
    // Writing to a Vec cannot fail.
    let _ = gz.write_all(bytes);
    gz.finish().unwrap_or_default()
}

/// Decompresses gzip bytes; an error when they are not gzip data.
pub fn gunzip(compressed: &[u8]) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let mut out = Vec::with_capacity(compressed.len().min(MAX_UNCOMPRESSED_BYTES) * 2);
    flate2::read::GzDecoder::new(compressed).take(MAX_UNCOMPRESSED_BYTES as u64 + 1).read_to_end(&mut out)?;
    if out.len() > MAX_UNCOMPRESSED_BYTES {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("decompresses to more than {MAX_UNCOMPRESSED_BYTES} bytes: not a bodyshape model file"),
        ));
    }
    Ok(out)
}

/// Largest decompressed model file (bytes); the shipped ones are well under 100 MB.
pub const MAX_UNCOMPRESSED_BYTES: usize = 1 << 30;

/// Why a binary model file cannot be read.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum BinError {
    #[error("not a {expected} file (magic bytes differ)")]
    Magic { expected: String },
    #[error("file format version {found}, this build reads version {expected}")]
    Version { found: u32, expected: u32 },
    #[error("file is truncated: needed {needed} more bytes for {what}")]
    Truncated { what: String, needed: usize },
    #[error("invalid {what}: {problem}")]
    Invalid { what: String, problem: String },
}

/// Appends typed little-endian fields to a byte buffer.
#[derive(Debug, Default)]
pub struct Writer {
    pub bytes: Vec<u8>,
}

impl Writer {
    /// A writer that starts with `magic` (8 bytes, padded) and `version`.
    pub fn new(magic: &str, version: u32) -> Self {
        let mut w = Self { bytes: Vec::new() };
        let mut tag = [b' '; 8];
        for (t, b) in tag.iter_mut().zip(magic.bytes()) {
            *t = b;
        }
        w.bytes.extend_from_slice(&tag);
        w.u32(version);
        w
    }
    pub fn u32(&mut self, v: u32) {
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f64(&mut self, v: f64) {
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }
    pub fn str(&mut self, s: &str) {
        self.u32(s.len() as u32);
        self.bytes.extend_from_slice(s.as_bytes());
    }
    pub fn f32s(&mut self, v: &[f32]) {
        self.u32(v.len() as u32);
        for x in v {
            self.bytes.extend_from_slice(&x.to_le_bytes());
        }
    }
    pub fn u32s(&mut self, v: &[u32]) {
        self.u32(v.len() as u32);
        for x in v {
            self.bytes.extend_from_slice(&x.to_le_bytes());
        }
    }
    pub fn u16s(&mut self, v: &[u16]) {
        self.u32(v.len() as u32);
        for x in v {
            self.bytes.extend_from_slice(&x.to_le_bytes());
        }
    }
    pub fn i16s(&mut self, v: &[i16]) {
        self.u32(v.len() as u32);
        for x in v {
            self.bytes.extend_from_slice(&x.to_le_bytes());
        }
    }
}

/// Reads the fields a [`Writer`] wrote, in the same order.
#[derive(Debug)]
pub struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// Checks the magic tag and the version and positions after them.
    pub fn new(bytes: &'a [u8], magic: &str, version: u32) -> Result<Self, BinError> {
        let mut tag = [b' '; 8];
        for (t, b) in tag.iter_mut().zip(magic.bytes()) {
            *t = b;
        }
        if bytes.len() < 12 || bytes[..8] != tag {
            return Err(BinError::Magic { expected: magic.trim().to_string() });
        }
        let mut r = Self { bytes, pos: 8 };
        let found = r.u32("version")?;
        if found != version {
            return Err(BinError::Version { found, expected: version });
        }
        Ok(r)
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], BinError> {
        let left = self.bytes.len() - self.pos;
        if n > left {
            return Err(BinError::Truncated { what: what.to_string(), needed: n - left });
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], BinError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N, what)?);
        Ok(a)
    }
    pub fn u32(&mut self, what: &str) -> Result<u32, BinError> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }
    pub fn f64(&mut self, what: &str) -> Result<f64, BinError> {
        Ok(f64::from_le_bytes(self.array(what)?))
    }
    pub fn str(&mut self, what: &str) -> Result<String, BinError> {
        let n = self.u32(what)? as usize;
        let b = self.take(n, what)?;
        String::from_utf8(b.to_vec())
            .map_err(|_| BinError::Invalid { what: what.to_string(), problem: "not UTF-8".into() })
    }
    fn len_checked(&mut self, what: &str, elem: usize) -> Result<usize, BinError> {
        let n = self.u32(what)? as usize;
        let left = self.bytes.len() - self.pos;
        let bytes = n.saturating_mul(elem);
        if bytes > left {
            return Err(BinError::Truncated { what: what.to_string(), needed: bytes - left });
        }
        Ok(n)
    }
    pub fn f32s(&mut self, what: &str) -> Result<Vec<f32>, BinError> {
        let n = self.len_checked(what, 4)?;
        let b = self.take(n * 4, what)?;
        Ok(b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    }
    pub fn u32s(&mut self, what: &str) -> Result<Vec<u32>, BinError> {
        let n = self.len_checked(what, 4)?;
        let b = self.take(n * 4, what)?;
        Ok(b.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    }
    pub fn u16s(&mut self, what: &str) -> Result<Vec<u16>, BinError> {
        let n = self.len_checked(what, 2)?;
        let b = self.take(n * 2, what)?;
        Ok(b.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect())
    }
    pub fn i16s(&mut self, what: &str) -> Result<Vec<i16>, BinError> {
        let n = self.len_checked(what, 2)?;
        let b = self.take(n * 2, what)?;
        Ok(b.chunks_exact(2).map(|c| i16::from_le_bytes([c[0], c[1]])).collect())
    }
    /// Errors unless every byte was read.
    pub fn finish(&self) -> Result<(), BinError> {
        if self.pos != self.bytes.len() {
            return Err(BinError::Invalid {
                what: "file".into(),
                problem: format!("{} unexpected trailing bytes", self.bytes.len() - self.pos),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_truncation_and_version() {
        let mut w = Writer::new("TEST", 3);
        w.str("hi");
        w.f32s(&[1.0, -2.5]);
        w.i16s(&[-7, 9]);
        let bytes = w.bytes;
        let mut r = Reader::new(&bytes, "TEST", 3).expect("header");
        assert_eq!(r.str("s").expect("s"), "hi");
        assert_eq!(r.f32s("f").expect("f"), vec![1.0, -2.5]);
        assert_eq!(r.i16s("i").expect("i"), vec![-7, 9]);
        r.finish().expect("all read");
        assert!(matches!(Reader::new(&bytes, "TEST", 4), Err(BinError::Version { found: 3, .. })));
        assert!(matches!(Reader::new(&bytes, "OTHER", 3), Err(BinError::Magic { .. })));
        let cut = &bytes[..bytes.len() - 3];
        let mut r = Reader::new(cut, "TEST", 3).expect("header");
        r.str("s").expect("s");
        r.f32s("f").expect("f");
        assert!(matches!(r.i16s("i"), Err(BinError::Truncated { .. })));
    }
}

#[cfg(test)]
mod damage_tests {
    use super::*;

    #[test]
    fn absurd_lengths_and_random_bytes_never_panic() {
        // A length field claiming 4 billion floats: a clear truncation error.
        let mut w = Writer::new("TEST", 1);
        w.u32(u32::MAX);
        let bytes = w.bytes;
        let mut r = Reader::new(&bytes, "TEST", 1).expect("header");
        assert!(matches!(r.f32s("huge"), Err(BinError::Truncated { .. })));
        // Pseudo-random garbage after a valid header.
        let mut x: u32 = 12345;
        for len in 0..200 {
            let mut b = Writer::new("TEST", 1).bytes;
            for _ in 0..len {
                x = x.wrapping_mul(1664525).wrapping_add(1013904223);
                b.push((x >> 24) as u8);
            }
            let mut r = Reader::new(&b, "TEST", 1).expect("header");
            let _ = r.str("s").and_then(|_| r.f32s("f")).and_then(|_| r.u16s("u")).and_then(|_| r.i16s("i"));
        }
    }
}
