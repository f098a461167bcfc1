//! PLY: a bounds-checked reader (ASCII and binary; meshes and point clouds, with or
//! without normals) and a binary little-endian writer for meshes.

use crate::cloud::PointCloud;
use crate::mesh::Mesh;

/// Binary little-endian PLY bytes of `mesh` (float positions, uchar-count int faces).
pub fn to_bytes(mesh: &Mesh) -> Vec<u8> {
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment bodyshape mesh: meters, world frame (y up, facing +z)\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.vertices.len(),
        mesh.triangles.len()
    );
    let mut out = header.into_bytes();
    out.reserve(mesh.vertices.len() * 12 + mesh.triangles.len() * 13);
    for v in &mesh.vertices {
        for c in v {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    for t in &mesh.triangles {
        out.push(3);
        for &i in t {
            out.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    out
}

/// Largest element count a PLY header may declare (50 million): larger files are
/// refused before anything is allocated.
pub const MAX_ELEMENTS: usize = 50_000_000;

/// Why bytes are not a readable PLY file.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlyError {
    #[error("not a PLY file (it must start with the line \"ply\")")]
    NotPly,
    #[error("PLY header: {0}")]
    Header(String),
    #[error("PLY data: {0}")]
    Data(String),
    #[error("vertex {0} has a non-finite coordinate (NaN or infinity)")]
    NonFinite(usize),
    #[error("face {face} refers to vertex {index}, but there are only {count} vertices")]
    IndexOutOfRange { face: usize, index: i64, count: usize },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Format {
    Ascii,
    LittleEndian,
    BigEndian,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }
}

#[derive(Clone, Debug)]
enum Property {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

/// Reads values in file order, ASCII words or binary scalars.
struct Values<'a> {
    format: Format,
    bytes: &'a [u8],
    at: usize,
}

impl Values<'_> {
    fn next(&mut self, t: Scalar) -> Result<f64, PlyError> {
        if self.format == Format::Ascii {
            while self.at < self.bytes.len() && self.bytes[self.at].is_ascii_whitespace() {
                self.at += 1;
            }
            let start = self.at;
            while self.at < self.bytes.len() && !self.bytes[self.at].is_ascii_whitespace() {
                self.at += 1;
            }
            if start == self.at {
                return Err(PlyError::Data("file ends before the data the header declares".into()));
            }
            let word = std::str::from_utf8(&self.bytes[start..self.at]).unwrap_or("?");
            return word.parse::<f64>().map_err(|_| PlyError::Data(format!("'{word}' is not a number")));
        }
        let n = t.size();
        let chunk = self
            .bytes
            .get(self.at..self.at + n)
            .ok_or_else(|| PlyError::Data("file ends before the data the header declares".into()))?;
        self.at += n;
        let mut b = [0u8; 8];
        b[..n].copy_from_slice(chunk);
        if self.format == Format::BigEndian {
            b[..n].reverse();
        }
        Ok(match t {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(b),
        })
    }
}

/// Splits the header into elements; returns them, the format and the data's offset.
fn parse_header(bytes: &[u8]) -> Result<(Vec<Element>, Format, usize), PlyError> {
    if !bytes.starts_with(b"ply\n") && !bytes.starts_with(b"ply\r\n") {
        return Err(PlyError::NotPly);
    }
    let end = bytes
        .windows(10)
        .position(|w| w == b"end_header")
        .ok_or_else(|| PlyError::Header("no end_header line".into()))?;
    let mut data_start = end + 10;
    if bytes.get(data_start) == Some(&b'\r') {
        data_start += 1;
    }
    if bytes.get(data_start) == Some(&b'\n') {
        data_start += 1;
    }
    let text = std::str::from_utf8(&bytes[..end]).map_err(|_| PlyError::Header("header is not text".into()))?;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        let words: Vec<&str> = line.split_whitespace().collect();
        let bad = |what: &str| PlyError::Header(format!("line {}: {what}", n + 1));
        match words.first().copied() {
            None | Some("comment") | Some("obj_info") => {}
            Some("format") => {
                format = Some(match (words.get(1).copied(), words.get(2).copied()) {
                    (Some("ascii"), Some("1.0")) => Format::Ascii,
                    (Some("binary_little_endian"), Some("1.0")) => Format::LittleEndian,
                    (Some("binary_big_endian"), Some("1.0")) => Format::BigEndian,
                    _ => return Err(bad("unknown format (ascii, binary_little_endian or binary_big_endian 1.0)")),
                })
            }
            Some("element") => {
                let (Some(name), Some(count), None) = (words.get(1), words.get(2), words.get(3)) else {
                    return Err(bad("element needs a name and a count"));
                };
                let count: usize = count.parse().map_err(|_| bad("element count is not a number"))?;
                if elements.iter().any(|e| e.name == *name) {
                    return Err(bad(&format!("a second '{name}' element")));
                }
                if count > MAX_ELEMENTS {
                    return Err(bad(&format!("{count} {name} elements is over the limit of {MAX_ELEMENTS}")));
                }
                elements.push(Element { name: name.to_string(), count, properties: Vec::new() });
            }
            Some("property") => {
                let element = elements.last_mut().ok_or_else(|| bad("property before any element"))?;
                let property = if words.get(1) == Some(&"list") {
                    let (Some(c), Some(i), Some(name), None) = (words.get(2), words.get(3), words.get(4), words.get(5))
                    else {
                        return Err(bad("list property needs a count type, an item type and a name"));
                    };
                    let c = Scalar::parse(c).ok_or_else(|| bad(&format!("unknown type '{c}'")))?;
                    let i = Scalar::parse(i).ok_or_else(|| bad(&format!("unknown type '{i}'")))?;
                    Property::List(name.to_string(), c, i)
                } else {
                    let (Some(t), Some(name), None) = (words.get(1), words.get(2), words.get(3)) else {
                        return Err(bad("property needs a type and a name"));
                    };
                    Property::Scalar(
                        name.to_string(),
                        Scalar::parse(t).ok_or_else(|| bad(&format!("unknown type '{t}'")))?,
                    )
                };
                element.properties.push(property);
            }
            Some(other) => return Err(bad(&format!("unknown keyword '{other}'"))),
        }
    }
    let format = format.ok_or_else(|| PlyError::Header("no format line".into()))?;
    Ok((elements, format, data_start))
}

/// Parses a PLY file (ASCII or binary, either byte order): the `vertex` element's
/// `x y z` (and `nx ny nz` when present) and the `face` element's index lists.
/// Other elements and properties are skipped. Element counts are checked against the
/// file's size before anything is allocated.
pub fn parse_bytes(bytes: &[u8]) -> Result<PointCloud, PlyError> {
    let (elements, format, data_start) = parse_header(bytes)?;
    let vertex =
        elements.iter().find(|e| e.name == "vertex").ok_or_else(|| PlyError::Header("no vertex element".into()))?;
    let index_of = |name: &str| vertex.properties.iter().position(|p| matches!(p, Property::Scalar(n, _) if n == name));
    let (Some(ix), Some(iy), Some(iz)) = (index_of("x"), index_of("y"), index_of("z")) else {
        return Err(PlyError::Header("the vertex element needs x, y and z properties".into()));
    };
    let normal_index = match (index_of("nx"), index_of("ny"), index_of("nz")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    // Every element record takes at least one byte (binary) or two (ASCII: a digit and
    // a separator) per property: a header promising more than the file holds is refused.
    let remaining = bytes.len().saturating_sub(data_start);
    let per_value = if format == Format::Ascii { 2 } else { 1 };
    let declared: usize = elements
        .iter()
        .map(|e| e.count.saturating_mul(e.properties.len().max(1) * per_value))
        .fold(0, usize::saturating_add);
    if declared > remaining {
        return Err(PlyError::Data(format!(
            "the header declares more data than the file holds ({remaining} bytes after the header)"
        )));
    }
    let mut values = Values { format, bytes: &bytes[data_start..], at: 0 };
    let mut out = PointCloud::default();
    for element in &elements {
        let is_vertex = element.name == "vertex";
        let is_face = element.name == "face";
        if is_vertex {
            out.points.reserve(element.count);
            if normal_index.is_some() {
                out.normals = Some(Vec::with_capacity(element.count));
            }
        }
        let mut scalars = vec![0.0f64; element.properties.len()];
        for record in 0..element.count {
            for (k, property) in element.properties.iter().enumerate() {
                match property {
                    Property::Scalar(_, t) => scalars[k] = values.next(*t)?,
                    Property::List(name, ct, it) => {
                        let count = values.next(*ct)?;
                        if !(0.0..=1024.0).contains(&count) || count.fract() != 0.0 {
                            return Err(PlyError::Data(format!("{} {record}: list length {count}", element.name)));
                        }
                        let mut items = Vec::with_capacity(count as usize);
                        for _ in 0..count as usize {
                            items.push(values.next(*it)?);
                        }
                        if is_face && (name == "vertex_indices" || name == "vertex_index") {
                            fan_triangles(&items, record, out.points.len(), &mut out.triangles)?;
                        }
                    }
                }
            }
            if is_vertex {
                let p = [scalars[ix], scalars[iy], scalars[iz]];
                if !p.iter().all(|c| c.is_finite() && c.abs() < f32::MAX as f64) {
                    return Err(PlyError::NonFinite(record));
                }
                out.points.push(p.map(|c| c as f32));
                if let (Some(n), Some(normals)) = (normal_index, out.normals.as_mut()) {
                    let v = n.map(|i| scalars[i]);
                    normals.push(if v.iter().all(|c| c.is_finite()) { v.map(|c| c as f32) } else { [0.0; 3] });
                }
            }
        }
    }
    Ok(out)
}

/// Appends the fan triangulation of one polygon, checking its indices.
fn fan_triangles(items: &[f64], face: usize, count: usize, out: &mut Vec<[u32; 3]>) -> Result<(), PlyError> {
    let mut idx = Vec::with_capacity(items.len());
    for &x in items {
        let i = x as i64;
        if x.fract() != 0.0 || i < 0 || i as usize >= count {
            return Err(PlyError::IndexOutOfRange { face, index: i, count });
        }
        idx.push(i as u32);
    }
    for k in 2..idx.len() {
        let t = [idx[0], idx[k - 1], idx[k]];
        if t[0] != t[1] && t[1] != t[2] && t[0] != t[2] {
            out.push(t);
        }
    }
    Ok(())
}

/// A triangle mesh from PLY bytes (vertices and faces; see [`parse_bytes`]).
pub fn parse_mesh(bytes: &[u8]) -> Result<Mesh, PlyMeshError> {
    let data = parse_bytes(bytes)?;
    Ok(Mesh::new(data.points, data.triangles)?)
}

/// Why PLY bytes are not a usable triangle mesh.
#[derive(Debug, thiserror::Error)]
pub enum PlyMeshError {
    #[error("{0}")]
    Ply(#[from] PlyError),
    #[error("{0}")]
    Mesh(#[from] crate::mesh::MeshError),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_counts_and_size() {
        let m = Mesh::new(vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], vec![[0, 1, 2]]).expect("mesh");
        let b = to_bytes(&m);
        let text = String::from_utf8_lossy(&b);
        assert!(text.contains("element vertex 3") && text.contains("element face 1"));
        let header_len = text.find("end_header\n").expect("header") + "end_header\n".len();
        assert_eq!(b.len() - header_len, 3 * 12 + 13);
    }

    #[test]
    fn reads_back_what_it_writes() {
        let m = crate::primitives::cuboid([0.0, 0.0, 0.0], [1.0, 2.0, 3.0]);
        let back = parse_mesh(&to_bytes(&m)).expect("ply");
        assert_eq!(back, m);
    }

    #[test]
    fn reads_ascii_point_clouds_with_normals_and_big_endian() {
        let ascii = "ply\nformat ascii 1.0\ncomment scan\nelement vertex 2\nproperty float x\nproperty float y\n\
                     property float z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty uchar red\n\
                     end_header\n0 1 2 0 0 1 255\n3 4 5 1 0 0 7\n";
        let d = parse_bytes(ascii.as_bytes()).expect("ascii");
        assert_eq!(d.points, vec![[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]]);
        assert_eq!(d.normals, Some(vec![[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]));
        assert!(d.triangles.is_empty());
        let mut be = b"ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty double x\nproperty double y\nproperty double z\nend_header\n".to_vec();
        for c in [1.5f64, -2.0, 0.25] {
            be.extend_from_slice(&c.to_be_bytes());
        }
        assert_eq!(parse_bytes(&be).expect("big endian").points, vec![[1.5, -2.0, 0.25]]);
    }

    #[test]
    fn refuses_broken_files_clearly() {
        assert_eq!(parse_bytes(b"solid x"), Err(PlyError::NotPly));
        let huge = b"ply\nformat binary_little_endian 1.0\nelement vertex 40000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
        assert!(matches!(parse_bytes(huge), Err(PlyError::Data(_))));
        let nan = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\nnan 0 0\n";
        assert_eq!(parse_bytes(nan.as_bytes()), Err(PlyError::NonFinite(0)));
        let bad_face = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
                        element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n";
        assert!(matches!(parse_bytes(bad_face.as_bytes()), Err(PlyError::IndexOutOfRange { index: 9, .. })));
        // Found by fuzzing (fuzz/ply_mesh): a second vertex element with other properties.
        let twice = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n\
                      element vertex 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0\n";
        assert!(matches!(parse_bytes(twice), Err(PlyError::Header(_))));
        let no_y = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n";
        assert!(matches!(parse_bytes(no_y.as_bytes()), Err(PlyError::Header(_))));
    }
}
