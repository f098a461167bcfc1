//! The triangle mesh type that crosses crate lines.

use nalgebra::Vector3;

/// A triangle mesh.
///
/// `vertices`: `[V][3]` positions in meters (world frame unless said otherwise),
/// stored as f32. `triangles`: `[T][3]` vertex indices, counter-clockwise seen from
/// outside, so face normals point out.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub vertices: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

/// Why a mesh is not usable.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MeshError {
    #[error("mesh has no vertices")]
    NoVertices,
    #[error("mesh has no triangles")]
    NoTriangles,
    #[error("vertex {0} has a non-finite coordinate")]
    NonFinite(usize),
    #[error("triangle {tri} refers to vertex {index}, but there are only {count} vertices")]
    IndexOutOfRange { tri: usize, index: u32, count: usize },
    #[error("triangle {0} repeats a vertex")]
    Degenerate(usize),
}

impl Mesh {
    /// A mesh from positions `[V][3]` (m) and triangles `[T][3]`, checked by [`Mesh::validate`].
    pub fn new(vertices: Vec<[f32; 3]>, triangles: Vec<[u32; 3]>) -> Result<Self, MeshError> {
        let mesh = Self { vertices, triangles };
        mesh.validate()?;
        Ok(mesh)
    }

    /// Checks finite coordinates, indices in range and no repeated index in a triangle.
    pub fn validate(&self) -> Result<(), MeshError> {
        if self.vertices.is_empty() {
            return Err(MeshError::NoVertices);
        }
        if self.triangles.is_empty() {
            return Err(MeshError::NoTriangles);
        }
        if let Some(i) = self.vertices.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
            return Err(MeshError::NonFinite(i));
        }
        let count = self.vertices.len();
        for (t, tri) in self.triangles.iter().enumerate() {
            if let Some(&index) = tri.iter().find(|&&i| i as usize >= count) {
                return Err(MeshError::IndexOutOfRange { tri: t, index, count });
            }
            if tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] {
                return Err(MeshError::Degenerate(t));
            }
        }
        Ok(())
    }

    /// Vertex `i` as an f64 vector (m).
    #[inline]
    pub fn vertex(&self, i: usize) -> Vector3<f64> {
        let v = self.vertices[i];
        Vector3::new(v[0] as f64, v[1] as f64, v[2] as f64)
    }

    /// The three corners of triangle `t` (m).
    #[inline]
    pub fn corners(&self, t: usize) -> [Vector3<f64>; 3] {
        let [a, b, c] = self.triangles[t];
        [self.vertex(a as usize), self.vertex(b as usize), self.vertex(c as usize)]
    }

    /// Axis-aligned bounds `(min, max)` of the vertices (m).
    pub fn bounds(&self) -> (Vector3<f64>, Vector3<f64>) {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for i in 0..self.vertices.len() {
            let v = self.vertex(i);
            lo = lo.inf(&v);
            hi = hi.sup(&v);
        }
        (lo, hi)
    }

    /// Area-weighted unit vertex normals `[V]` (outward for CCW faces; zero where
    /// every incident face is degenerate).
    pub fn vertex_normals(&self) -> Vec<Vector3<f64>> {
        normal_sums(&self.vertices_f64(), &self.triangles)
            .into_iter()
            .map(|m| m.try_normalize(0.0).unwrap_or_else(Vector3::zeros))
            .collect()
    }

    /// Translates every vertex by `d` (m).
    pub fn translate(&mut self, d: Vector3<f64>) {
        for v in &mut self.vertices {
            for k in 0..3 {
                v[k] = (v[k] as f64 + d[k]) as f32;
            }
        }
    }

    /// Positions as f64 vectors `[V]` (m), for solving.
    pub fn vertices_f64(&self) -> Vec<Vector3<f64>> {
        (0..self.vertices.len()).map(|i| self.vertex(i)).collect()
    }

    /// Replaces the positions with f64 vectors `[V]` (m), stored as f32.
    pub fn set_vertices_f64(&mut self, positions: &[Vector3<f64>]) {
        self.vertices = positions.iter().map(|p| [p.x as f32, p.y as f32, p.z as f32]).collect();
    }
}

/// Signed volume (m³) enclosed by a closed mesh by the divergence theorem:
/// `V = Σ_t (a · (b × c)) / 6`; positive for outward (CCW) faces. Meaningful only
/// for closed meshes (see [`crate::topology::check_closed`]).
pub fn signed_volume(mesh: &Mesh) -> f64 {
    (0..mesh.triangles.len())
        .map(|t| {
            let [a, b, c] = mesh.corners(t);
            a.dot(&b.cross(&c))
        })
        .sum::<f64>()
        / 6.0
}

/// Surface area (m²): `A = Σ_t ‖(b − a) × (c − a)‖ / 2`.
pub fn surface_area(mesh: &Mesh) -> f64 {
    (0..mesh.triangles.len())
        .map(|t| {
            let [a, b, c] = mesh.corners(t);
            (b - a).cross(&(c - a)).norm()
        })
        .sum::<f64>()
        / 2.0
}

/// Centroid (m) of the solid a closed mesh encloses (signed tetrahedra from the origin).
pub fn volume_centroid(mesh: &Mesh) -> Vector3<f64> {
    let mut moment = Vector3::zeros();
    let mut volume = 0.0;
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        let v = a.dot(&b.cross(&c)) / 6.0;
        volume += v;
        moment += (a + b + c) * (v / 4.0);
    }
    if volume.abs() > 0.0 { moment / volume } else { Vector3::zeros() }
}

/// The translation (m) that puts the lowest vertex on y = 0 and the horizontal (x, z)
/// volume centroid at the origin (CONVENTIONS.md, synthetic ground truth).
pub fn ground_placement(mesh: &Mesh) -> Vector3<f64> {
    let (lo, _) = mesh.bounds();
    let c = volume_centroid(mesh);
    Vector3::new(-c.x, -lo.y, -c.z)
}

/// Per vertex, the sum `m_i = Σ_(t ∋ i) (b − a) × (c − a)` over its incident
/// triangles `(a, b, c)` `[V]` (m²; each face counts twice its area along its
/// normal): normalised, the area-weighted vertex normal.
pub fn normal_sums(v: &[Vector3<f64>], triangles: &[[u32; 3]]) -> Vec<Vector3<f64>> {
    let mut n = vec![Vector3::zeros(); v.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| v[i as usize]);
        let face = (b - a).cross(&(c - a));
        for &i in t {
            n[i as usize] += face;
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_cube_volume_centroid_and_placement() {
        let mut m = crate::primitives::cuboid([0.0; 3], [1.0; 3]);
        m.translate(Vector3::new(2.0, 3.0, -1.0));
        assert!((signed_volume(&m) - 1.0).abs() < 1e-12);
        assert!((volume_centroid(&m) - Vector3::new(2.5, 3.5, -0.5)).norm() < 1e-12);
        assert!((ground_placement(&m) - Vector3::new(-2.5, -3.0, 0.5)).norm() < 1e-12);
        let box_123 = crate::primitives::cuboid([0.0; 3], [1.0, 2.0, 3.0]);
        assert!((surface_area(&box_123) - 22.0).abs() < 1e-12, "2·(1·2 + 2·3 + 1·3)");
    }

    #[test]
    fn validate_rejects_bad_meshes() {
        let v = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        assert!(Mesh::new(v.clone(), vec![[0, 1, 2]]).is_ok());
        assert_eq!(
            Mesh::new(v.clone(), vec![[0, 1, 3]]),
            Err(MeshError::IndexOutOfRange { tri: 0, index: 3, count: 3 })
        );
        assert_eq!(Mesh::new(v.clone(), vec![[0, 1, 1]]), Err(MeshError::Degenerate(0)));
        let mut nan = v.clone();
        nan[1][2] = f32::NAN;
        assert_eq!(Mesh::new(nan, vec![[0, 1, 2]]), Err(MeshError::NonFinite(1)));
        assert_eq!(Mesh::new(v, vec![]), Err(MeshError::NoTriangles));
    }
}
