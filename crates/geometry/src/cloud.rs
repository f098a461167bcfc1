//! The raw-scan type: points with optional normals and optional triangles.

/// Points read from a scan file (PLY or OBJ).
///
/// `points`: `[P][3]` positions as stored (meters by convention); `normals`: `[P][3]`
/// when the file has them (not necessarily unit length); `triangles`: `[T][3]` when
/// the file is a mesh (polygons fan-triangulated), empty for point clouds.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud {
    pub points: Vec<[f32; 3]>,
    pub normals: Option<Vec<[f32; 3]>>,
    pub triangles: Vec<[u32; 3]>,
}
