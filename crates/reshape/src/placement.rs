//! The edited body where the photo's body is: same pose, same turn, same camera, the
//! feet on the same ground.

use bodyshape_body::Pose;
use bodyshape_fit::linear_body::turn;
use bodyshape_geometry::Mesh;
use bodyshape_scape::ScapeModel;
use nalgebra::Vector3;

/// The body of shape `beta_new` placed as `fitted` (the body of `beta_old` in `pose`,
/// turned by `turn_rad` about the vertical and placed in the world, m).
///
/// With the pose fixed, SCAPE is linear in β (A_t = R_p S_t(β) Q_t), so the edited
/// body is `fitted + turn(ψ) [P(β_new) − P(β_old)]` with P the anchored rebuild
/// (Eq. 3.10). Then it is put back on the ground: its lowest point at the fitted
/// body's lowest height and its pelvis (the root part's vertices) above the same
/// spot — a taller body grows upward, the feet stay where they stood.
pub fn body_in_photo(
    model: &ScapeModel,
    fitted: &Mesh,
    beta_old: &[f64],
    beta_new: &[f64],
    pose: &Pose,
    turn_rad: f64,
) -> Mesh {
    let old = model.posed_vertices(beta_old, pose);
    let new = model.posed_vertices(beta_new, pose);
    let r = turn(turn_rad);
    let mut moved: Vec<Vector3<f64>> =
        fitted.vertices_f64().iter().zip(old.iter().zip(&new)).map(|(v, (a, b))| v + r * (b - a)).collect();
    let root_mean = |v: &[Vector3<f64>]| {
        let (mut sum, mut n) = (Vector3::zeros(), 0usize);
        for (i, p) in v.iter().enumerate() {
            if model.body.skin.dominant(i) == 0 {
                sum += p;
                n += 1;
            }
        }
        sum / n.max(1) as f64
    };
    let lowest = |v: &[Vector3<f64>]| v.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
    let before = fitted.vertices_f64();
    let (root_before, root_after) = (root_mean(&before), root_mean(&moved));
    let shift =
        Vector3::new(root_before.x - root_after.x, lowest(&before) - lowest(&moved), root_before.z - root_after.z);
    for v in &mut moved {
        *v += shift;
    }
    let mut mesh = Mesh { vertices: Vec::new(), triangles: fitted.triangles.clone() };
    mesh.set_vertices_f64(&moved);
    mesh
}
