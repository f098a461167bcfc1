//! Wavefront OBJ: a strict reader for triangle meshes and a writer.
//!
//! Reads `v x y z` and `f a b c` lines (`a/b/c` and negative indices allowed);
//! ignores normals, texture coordinates, groups and materials. Faces with more
//! than three corners are an error: bodyshape meshes are triangles.

use crate::cloud::PointCloud;
use crate::mesh::{Mesh, MeshError};
use std::fmt::Write as _;

/// Why an OBJ text is not a usable triangle mesh. Line numbers start at 1.
#[derive(Debug, thiserror::Error)]
pub enum ObjError {
    #[error("line {line}: {problem}")]
    Syntax { line: usize, problem: String },
    #[error("line {line}: face has {corners} corners; only triangles are supported")]
    NotTriangle { line: usize, corners: usize },
    #[error("line {line}: coordinate is not finite (NaN or infinity)")]
    NonFinite { line: usize },
    #[error("{0}")]
    Mesh(#[from] MeshError),
    #[error("file is not UTF-8 text")]
    NotText,
}

/// Parses OBJ text into a validated triangle mesh.
pub fn parse(text: &str) -> Result<Mesh, ObjError> {
    let cloud = read(text)?;
    Ok(Mesh::new(cloud.points, cloud.triangles)?)
}

/// Parses OBJ bytes as a scan: `v` points, `vn` normals (kept when there is one per
/// point) and triangles when there are faces (a point cloud has none).
pub fn parse_cloud(bytes: &[u8]) -> Result<PointCloud, ObjError> {
    let text = std::str::from_utf8(bytes).map_err(|_| ObjError::NotText)?;
    let mut cloud = read(text)?;
    if cloud.points.is_empty() {
        return Err(ObjError::Mesh(MeshError::NoVertices));
    }
    if cloud.normals.as_ref().is_some_and(|n| n.len() != cloud.points.len()) {
        cloud.normals = None;
    }
    Ok(cloud)
}

/// Three finite coordinates from the rest of a `v` or `vn` line.
fn coordinates<'a>(words: &mut impl Iterator<Item = &'a str>, line: usize) -> Result<[f32; 3], ObjError> {
    let mut p = [0f32; 3];
    for c in &mut p {
        let word = words.next().ok_or_else(|| ObjError::Syntax { line, problem: "needs three coordinates".into() })?;
        let value: f64 =
            word.parse().map_err(|_| ObjError::Syntax { line, problem: format!("'{word}' is not a number") })?;
        if !value.is_finite() || value.abs() > f32::MAX as f64 {
            return Err(ObjError::NonFinite { line });
        }
        *c = value as f32;
    }
    Ok(p)
}

/// The `v`, `vn` and `f` lines of OBJ text.
fn read(text: &str) -> Result<PointCloud, ObjError> {
    let mut vertices: Vec<[f32; 3]> = Vec::new();
    let mut normals: Vec<[f32; 3]> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let content = raw.split('#').next().unwrap_or("").trim();
        let mut words = content.split_whitespace();
        match words.next() {
            Some("v") => vertices.push(coordinates(&mut words, line)?),
            Some("vn") => normals.push(coordinates(&mut words, line)?),
            Some("f") => {
                let corners: Vec<&str> = words.collect();
                if corners.len() != 3 {
                    if corners.len() < 3 {
                        return Err(ObjError::Syntax {
                            line,
                            problem: format!("face has {} corners; needs 3", corners.len()),
                        });
                    }
                    return Err(ObjError::NotTriangle { line, corners: corners.len() });
                }
                let mut tri = [0u32; 3];
                for (slot, corner) in tri.iter_mut().zip(&corners) {
                    let index_text = corner.split('/').next().unwrap_or("");
                    let index: i64 = index_text
                        .parse()
                        .map_err(|_| ObjError::Syntax { line, problem: format!("'{corner}' is not a vertex index") })?;
                    let resolved = if index > 0 {
                        index - 1
                    } else if index < 0 {
                        vertices.len() as i64 + index
                    } else {
                        -1
                    };
                    if resolved < 0 || resolved >= vertices.len() as i64 {
                        return Err(ObjError::Syntax {
                            line,
                            problem: format!(
                                "vertex index {index} is out of range ({} vertices so far)",
                                vertices.len()
                            ),
                        });
                    }
                    *slot = resolved as u32;
                }
                triangles.push(tri);
            }
            _ => {}
        }
    }
    let normals = (!normals.is_empty()).then_some(normals);
    Ok(PointCloud { points: vertices, normals, triangles })
}

/// Parses OBJ bytes (must be UTF-8).
pub fn parse_bytes(bytes: &[u8]) -> Result<Mesh, ObjError> {
    let text = std::str::from_utf8(bytes).map_err(|_| ObjError::NotText)?;
    parse(text)
}

/// OBJ text of `mesh` (positions with 6 decimals: micrometres).
pub fn to_string(mesh: &Mesh) -> String {
    let mut s = String::with_capacity(mesh.vertices.len() * 36 + mesh.triangles.len() * 24);
    s.push_str("# bodyshape mesh: meters, world frame (y up, facing +z)\n");
    for v in &mesh.vertices {
        let _ = writeln!(s, "v {:.6} {:.6} {:.6}", v[0], v[1], v[2]);
    }
    for t in &mesh.triangles {
        let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors() {
        let text = "# t\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1/1 -1 2\n";
        let m = parse(text).expect("parses");
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 3, 1]]);
        let again = parse(&to_string(&m)).expect("round trip");
        assert_eq!(again, m);
        assert!(matches!(
            parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 4 3\n"),
            Err(ObjError::NotTriangle { line: 5, corners: 4 })
        ));
        assert!(matches!(parse("v 0 nan 0\n"), Err(ObjError::NonFinite { line: 1 })));
        assert!(matches!(parse("v 0 0\n"), Err(ObjError::Syntax { line: 1, .. })));
        assert!(matches!(parse("v 0 0 0\nf 1 2 3\n"), Err(ObjError::Syntax { line: 2, .. })));
        assert!(matches!(parse(""), Err(ObjError::Mesh(MeshError::NoVertices))));
        let cloud = parse_cloud(b"v 0 0 0\nv 1 0 0\nvn 0 0 1\nvn 0 1 0\n").expect("cloud");
        assert_eq!(cloud.points.len(), 2);
        assert_eq!(cloud.normals.as_deref(), Some(&[[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]][..]));
        assert!(cloud.triangles.is_empty());
    }
}
