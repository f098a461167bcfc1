//! Body parts of the triangles and their rigid rotations `R_p` (Eq. 3.11–3.12).
//!
//! Part p is the segment driven by skeleton joint p; a triangle belongs to the part
//! that is the dominant skinning joint of most of its vertices (ties: first vertex).

use bodyshape_body::{BodyModel, Skeleton};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Part index `[T]` of every template triangle.
pub fn triangle_parts(model: &BodyModel) -> Vec<u16> {
    model
        .template
        .triangles
        .iter()
        .map(|tri| {
            let p = tri.map(|i| model.skin.dominant(i as usize));
            let part = if p[1] == p[2] { p[1] } else { p[0] };
            part as u16
        })
        .collect()
}

/// Global rotations `R_p` `[J]` of every part for local joint rotations `rotations`
/// (the rotation of the posed frame `F_p`, lecture notes "Animating skeleton").
pub fn part_rotations(skeleton: &Skeleton, rotations: &[UnitQuaternion<f64>]) -> Vec<Matrix3<f64>> {
    let mut global: Vec<UnitQuaternion<f64>> = Vec::with_capacity(skeleton.len());
    for j in 0..skeleton.len() {
        let g = match skeleton.parents[j] {
            None => rotations[j],
            Some(p) => global[p] * rotations[j],
        };
        global.push(g);
    }
    global.iter().map(|q| q.to_rotation_matrix().into_inner()).collect()
}

/// Rotation `R` minimising `Σ ‖R a_i − b_i‖²` over centred point sets (Kabsch), used to
/// estimate part rotations of example meshes whose pose is unknown (registered scans).
pub fn kabsch(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Matrix3<f64> {
    let ca = a.iter().sum::<Vector3<f64>>() / a.len().max(1) as f64;
    let cb = b.iter().sum::<Vector3<f64>>() / b.len().max(1) as f64;
    let mut h = Matrix3::zeros();
    for (p, q) in a.iter().zip(b) {
        h += (q - cb) * (p - ca).transpose();
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else { return Matrix3::identity() };
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    u * d * vt
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kabsch_recovers_a_rotation() {
        let r = nalgebra::Rotation3::from_euler_angles(0.2, 0.7, -0.4).into_inner();
        let a: Vec<Vector3<f64>> =
            (0..10).map(|i| Vector3::new(i as f64, (i * i) as f64 * 0.1, (i as f64).sin())).collect();
        let b: Vec<Vector3<f64>> = a.iter().map(|p| r * p + Vector3::new(1.0, 2.0, 3.0)).collect();
        assert!((kabsch(&a, &b) - r).norm() < 1e-9);
    }
}
