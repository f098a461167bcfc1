//! PLY output (binary little-endian) for meshes.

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
}
