//! Property test (proptest, fixed seed): the rasterised mask area of a body facing the
//! camera does not change when the body moves parallel to the image plane (away from
//! the border), up to pixelisation of its outline.

use bodyshape_geometry::primitives::cuboid;
use bodyshape_synth::Rig;
use bodyshape_synth::raster::rasterise_mask;
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, rng_seed: proptest::test_runner::RngSeed::Fixed(20261212), .. ProptestConfig::default() })]

    #[test]
    fn mask_area_is_invariant_to_moving_along_the_image_plane(
        w in 0.1f64..0.5,
        h in 0.3f64..1.2,
        dx in -0.4f64..0.4,
        dy in -0.3f64..0.3,
    ) {
        let camera = Rig::default_rig().views[0].1.clone(); // at z = 4 m, looking along −z
        // A thin board (1 cm deep) facing the camera, centred at height 1 m.
        let board = |x: f64, y: f64| cuboid([x - w / 2.0, y + 1.0 - h / 2.0, -0.005], [x + w / 2.0, y + 1.0 + h / 2.0, 0.005]);
        let area = |m| rasterise_mask(&m, &camera).iter().filter(|&&p| p > 127).count() as f64;
        let (a0, a1) = (area(board(0.0, 0.0)), area(board(dx, dy)));
        // The front face projects to the same rectangle wherever it is on its plane;
        // its outline is quantised to pixels and the 1 cm sides add a sliver.
        let scale = camera.fx / (camera.position.z - 0.005);
        let outline_px = 2.0 * (w + h) * scale;
        prop_assert!((a1 - a0).abs() <= 0.5 * outline_px + 4.0, "area {} vs {} (outline {} px)", a1, a0, outline_px);
    }
}
