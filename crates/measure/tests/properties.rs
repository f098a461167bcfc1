//! Property tests of the geometry core (proptest, fixed seed):
//! the volume of a closed mesh is invariant to rigid motion and scales with s³;
//! tape girths (convex-hull perimeters of plane sections) scale with s.

use bodyshape_geometry::Mesh;
use bodyshape_geometry::mesh::signed_volume;
use bodyshape_geometry::primitives::{cuboid, uv_sphere};
use bodyshape_measure::girth::{Plane, convex_hull, perimeter, section_points};
use nalgebra::{Rotation3, Vector3};
use proptest::prelude::*;

/// `mesh` moved by `x ↦ s R x + t`.
fn moved(mesh: &Mesh, s: f64, r: &Rotation3<f64>, t: Vector3<f64>) -> Mesh {
    let v: Vec<Vector3<f64>> = mesh.vertices_f64().iter().map(|p| r * p * s + t).collect();
    let mut m = mesh.clone();
    m.set_vertices_f64(&v);
    m
}

/// A closed test body: a sphere or a box of the given size.
fn body(kind: bool, size: f64) -> Mesh {
    if kind {
        uv_sphere([0.1, 0.9, -0.2], size, 16, 32)
    } else {
        cuboid([-size, 0.0, -0.5 * size], [size, 2.0 * size, 0.7 * size])
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, rng_seed: proptest::test_runner::RngSeed::Fixed(20261212), .. ProptestConfig::default() })]

    #[test]
    fn volume_is_invariant_to_rigid_motion_and_scales_with_the_cube(
        kind in any::<bool>(),
        size in 0.05f64..1.0,
        axis in (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0),
        angle in -3.1f64..3.1,
        t in (-5.0f64..5.0, -5.0f64..5.0, -5.0f64..5.0),
        s in 0.2f64..5.0,
    ) {
        let m = body(kind, size);
        let axis = Vector3::new(axis.0, axis.1, axis.2);
        prop_assume!(axis.norm() > 1e-3);
        let r = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
        let v0 = signed_volume(&m);
        let rigid = signed_volume(&moved(&m, 1.0, &r, Vector3::new(t.0, t.1, t.2)));
        // f32 vertex storage: relative error of order 1e-6.
        prop_assert!((rigid / v0 - 1.0).abs() < 1e-4, "rigid: {} vs {}", rigid, v0);
        let scaled = signed_volume(&moved(&m, s, &Rotation3::identity(), Vector3::zeros()));
        prop_assert!((scaled / (v0 * s * s * s) - 1.0).abs() < 1e-4, "scaled by {}: {} vs {}", s, scaled, v0 * s * s * s);
    }

    #[test]
    fn girths_scale_with_the_body(kind in any::<bool>(), size in 0.05f64..1.0, s in 0.2f64..5.0, at in 0.2f64..0.8) {
        let m = body(kind, size);
        let (lo, hi) = m.bounds();
        let y = lo.y + at * (hi.y - lo.y);
        let girth = |mesh: &Mesh, y: f64| perimeter(&convex_hull(&section_points(mesh, &Plane::horizontal(y), |_| true)));
        let g0 = girth(&m, y);
        prop_assume!(g0 > 1e-3);
        let g = girth(&moved(&m, s, &Rotation3::identity(), Vector3::zeros()), y * s);
        prop_assert!((g / (g0 * s) - 1.0).abs() < 1e-4, "scaled by {}: {} vs {}", s, g, g0 * s);
    }
}
