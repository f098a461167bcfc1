//! OBJ meshes and OBJ point clouds: a parsed mesh is valid; closedness checks and
//! volume never panic on it.
#![no_main]
use bodyshape_fuzz as _;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(mesh) = bodyshape_geometry::obj::parse_bytes(data) {
        assert!(mesh.validate().is_ok());
        if bodyshape_geometry::topology::check_closed(&mesh).is_ok() {
            let _ = bodyshape_geometry::mesh::signed_volume(&mesh);
        }
    }
    let _ = bodyshape_geometry::obj::parse_cloud(data);
});
