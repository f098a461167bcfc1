//! Property test (proptest, fixed seed): the SCAPE rebuild (Eq. 3.10) is invariant to
//! the anchored vertex up to a translation.

use bodyshape_geometry::primitives::uv_sphere;
use bodyshape_scape::rebuild::Rebuilder;
use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, rng_seed: proptest::test_runner::RngSeed::Fixed(20261212), .. ProptestConfig::default() })]

    #[test]
    fn rebuild_does_not_depend_on_the_anchor(
        a in 0usize..200,
        b in 0usize..200,
        gradients in proptest::collection::vec(proptest::array::uniform9(-0.3f64..0.3), 1),
        wobble in 0.0f64..0.2,
    ) {
        let mesh = uv_sphere([0.0, 1.0, 0.0], 0.5, 10, 20);
        let n = mesh.vertices.len();
        let (a, b) = (a % n, b % n);
        // Per-triangle gradients: one random affine map plus a smooth variation.
        let g = Matrix3::from_row_slice(&gradients[0]) + Matrix3::identity();
        let v = mesh.vertices_f64();
        let grads: Vec<Matrix3<f64>> = mesh
            .triangles
            .iter()
            .map(|t| g * (1.0 + wobble * v[t[0] as usize].y))
            .collect();
        let ya = Rebuilder::new(&mesh, a).expect("factor").rebuild(&grads);
        let yb = Rebuilder::new(&mesh, b).expect("factor").rebuild(&grads);
        let shift: Vector3<f64> = ya.iter().zip(&yb).map(|(p, q)| p - q).sum::<Vector3<f64>>() / n as f64;
        let worst = ya.iter().zip(&yb).map(|(p, q)| (p - q - shift).norm()).fold(0.0, f64::max);
        prop_assert!(worst < 1e-8, "anchors {} and {}: {}", a, b, worst);
        prop_assert!(ya[a].norm() < 1e-12 && yb[b].norm() < 1e-12);
    }
}
