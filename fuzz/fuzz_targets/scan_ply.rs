//! Scan point clouds (PLY) as `register` prepares them: checked, normals, hole flags.
#![no_main]
use bodyshape_fuzz as _;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(cloud) = bodyshape_geometry::ply::parse_bytes(data)
        && cloud.points.len() <= 20_000
        && let Ok(scan) = bodyshape_register::Scan::new(&cloud)
    {
        assert_eq!(scan.normals.len(), scan.points.len());
        assert!(scan.normals.iter().all(|n| (n.norm() - 1.0).abs() < 1e-6));
    }
});
