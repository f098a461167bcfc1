//! PLY meshes: parsed indices are in range; a mesh built from them is valid.
#![no_main]
use bodyshape_fuzz as _;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(cloud) = bodyshape_geometry::ply::parse_bytes(data) {
        let n = cloud.points.len();
        assert!(cloud.triangles.iter().flatten().all(|&i| (i as usize) < n));
        assert!(cloud.normals.as_ref().is_none_or(|v| v.len() == n));
    }
    if let Ok(mesh) = bodyshape_geometry::ply::parse_mesh(data) {
        assert!(mesh.validate().is_ok());
    }
});
