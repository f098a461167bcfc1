//! Closed, outward-oriented analytic meshes for tests and checks: a UV sphere and an
//! axis-aligned box.

use crate::mesh::Mesh;
use std::f64::consts::PI;

/// UV sphere of radius `r` (m) centred at `c`: `rings` latitude bands, `segments`
/// longitude steps, fans at the poles; counter-clockwise seen from outside.
pub fn uv_sphere(c: [f64; 3], r: f64, rings: usize, segments: usize) -> Mesh {
    let rings = rings.max(2);
    let segments = segments.max(3);
    let mut v = vec![[c[0] as f32, (c[1] + r) as f32, c[2] as f32]];
    for i in 1..rings {
        let theta = PI * i as f64 / rings as f64;
        for j in 0..segments {
            let phi = 2.0 * PI * j as f64 / segments as f64;
            v.push([
                (c[0] + r * theta.sin() * phi.cos()) as f32,
                (c[1] + r * theta.cos()) as f32,
                (c[2] + r * theta.sin() * phi.sin()) as f32,
            ]);
        }
    }
    v.push([c[0] as f32, (c[1] - r) as f32, c[2] as f32]);
    let south = (v.len() - 1) as u32;
    let at = |i: usize, j: usize| (1 + (i - 1) * segments + j % segments) as u32;
    let mut t = Vec::new();
    for j in 0..segments {
        t.push([0, at(1, j + 1), at(1, j)]);
        t.push([south, at(rings - 1, j), at(rings - 1, j + 1)]);
    }
    for i in 1..rings - 1 {
        for j in 0..segments {
            t.push([at(i, j), at(i, j + 1), at(i + 1, j)]);
            t.push([at(i, j + 1), at(i + 1, j + 1), at(i + 1, j)]);
        }
    }
    Mesh { vertices: v, triangles: t }
}

/// Axis-aligned box between `lo` and `hi` (m), two triangles a face, outward.
pub fn cuboid(lo: [f64; 3], hi: [f64; 3]) -> Mesh {
    let p =
        |x: usize, y: usize, z: usize| [[lo[0], hi[0]][x] as f32, [lo[1], hi[1]][y] as f32, [lo[2], hi[2]][z] as f32];
    let vertices = vec![p(0, 0, 0), p(1, 0, 0), p(1, 1, 0), p(0, 1, 0), p(0, 0, 1), p(1, 0, 1), p(1, 1, 1), p(0, 1, 1)];
    let triangles = vec![
        [0, 2, 1],
        [0, 3, 2],
        [4, 5, 6],
        [4, 6, 7],
        [0, 1, 5],
        [0, 5, 4],
        [2, 3, 7],
        [2, 7, 6],
        [1, 2, 6],
        [1, 6, 5],
        [0, 4, 7],
        [0, 7, 3],
    ];
    Mesh { vertices, triangles }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::topology::check_closed;

    #[test]
    fn primitives_are_closed_and_valid() {
        for m in [uv_sphere([0.0, 1.0, 0.0], 0.3, 8, 12), cuboid([0.0; 3], [1.0, 2.0, 3.0])] {
            m.validate().expect("valid");
            check_closed(&m).expect("closed");
            assert!(crate::mesh::signed_volume(&m) > 0.0);
        }
    }
}
