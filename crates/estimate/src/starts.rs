//! The refinement's starts from the regressors: regression targets (β, the pose's
//! axis-angle rotations, the root relative to the first view's ground point), the
//! mixture's ambiguous experts, and the mirror world a side camera at −x is read in.

use crate::regressors::Setting;
use anyhow::{Context, Result};
use bodyshape_body::Pose;
use bodyshape_features::extract::mask_features;
use bodyshape_fit::View;
use bodyshape_learn::Regressor;
use bodyshape_scape::ScapeModel;
use bodyshape_synth::Rig;
use bodyshape_synth::sample::SampleParams;
use nalgebra::Vector3;

/// Regression targets of a sample `[K + 3J + 3]`: β, then the pose's axis-angle
/// rotations per joint (rad; joint 0's is the rotation about the vertical) and the
/// root translation (m) less `ground` (the first view's ground point, so the
/// translation is relative to where the silhouette stands; zero for absolute targets).
pub fn targets(params: &SampleParams, components: usize, ground: &Vector3<f64>) -> Vec<f64> {
    let mut t = params.beta.clone().unwrap_or_else(|| vec![0.0; components]);
    t.extend(params.pose.axis_angle.iter().flat_map(|a| [a.x, a.y, a.z]));
    t.extend((params.pose.root_translation - ground).iter());
    t
}

/// The horizontal ground point (m, y = 0) of the first view of `features`.
pub fn ground_offset(features: &bodyshape_features::extract::MaskFeatures) -> Vector3<f64> {
    features.ground.first().map_or(Vector3::zeros(), |g| Vector3::new(g.point.x, 0.0, g.point.z))
}

/// A prediction of [`targets`] relative to `ground` made absolute (in place).
pub fn add_ground(t: &mut [f64], components: usize, joints: usize, ground: &Vector3<f64>) {
    let r = components + 3 * joints;
    if r + 2 < t.len() {
        for c in 0..3 {
            t[r + c] += ground[c];
        }
    }
}

/// The refinement's starts `(β [K], pose)` from features `x`: the blended regression
/// first, then, where the mixture is ambiguous, each likely expert's answer
/// ([`Regressor::ambiguous_experts`]); the root placed from `ground` (world, m).
pub fn refinement_starts(
    reg: &Regressor,
    x: &[f32],
    components: usize,
    joints: usize,
    ground: &Vector3<f64>,
) -> Vec<(Vec<f64>, Pose)> {
    std::iter::once(reg.predict(x))
        .chain(reg.ambiguous_experts(x, bodyshape_learn::regressor::AMBIGUOUS_POSTERIOR).into_iter().map(|(_, t)| t))
        .map(|mut t| {
            add_ground(&mut t, components, joints, ground);
            split_targets(&t, components, joints)
        })
        .collect()
}

/// Horizontal unit directions (world) from the origin toward each view's camera of
/// `rig` (views whose camera stands on the vertical through the origin left out).
pub fn rig_directions(rig: &Rig) -> Vec<(String, Vector3<f64>)> {
    rig.views
        .iter()
        .filter_map(|(n, c)| Vector3::new(c.position.x, 0.0, c.position.z).try_normalize(1e-9).map(|d| (n.clone(), d)))
        .collect()
}

/// The regressor's starts for calibrated views, and how the views were read.
#[derive(Debug)]
pub struct Regressed {
    /// Refinement starts `(β [K], pose)`, world frame of the views ([`refinement_starts`]).
    pub starts: Vec<(Vec<f64>, Pose)>,
    /// True when the views were regressed as their mirror image ([`seen_mirrored`]).
    pub mirrored: bool,
    /// Views whose camera stands far (> 30°, about the vertical) from where the
    /// training rig had that view, with the angle (°): their regression start may be poor.
    pub off_rig: Vec<(String, f64)>,
}

/// Horizontal unit direction (world) from the body toward the camera of view `name`
/// in the rig the regressors were trained on (the default rig, the body at the origin).
pub fn trained_direction(name: &str) -> Option<Vector3<f64>> {
    let rig = Rig::default_rig();
    let c = rig.views.iter().find(|v| v.0 == name)?.1.position;
    Vector3::new(c.x, 0.0, c.z).try_normalize(1e-9)
}

/// Whether `directions` (horizontal unit vectors from the body toward each named
/// view's camera, world) match the mirror image of the training rig (x ↦ −x) better
/// than the rig itself: a "side" camera at −x sees the body's right side, which the
/// regressors, trained with the left side in view, only read correctly mirrored.
pub fn seen_mirrored(directions: &[(String, Vector3<f64>)]) -> bool {
    let (mut direct, mut mirror) = (0.0, 0.0);
    for (name, d) in directions {
        if let Some(t) = trained_direction(name) {
            direct += d.dot(&t);
            mirror += d.dot(&Vector3::new(-t.x, t.y, t.z));
        }
    }
    mirror > direct + 1e-6
}

/// Regresses starts for `views` with `reg` (setting `setting`, known height `height_m`
/// or 0): the masks' features, the mixture's starts placed from the first view's
/// ground point. Views that see the mirror image of the training rig
/// ([`seen_mirrored`]) are regressed mirrored — cameras [`bodyshape_synth::Camera::mirrored`], masks
/// flipped — and each start mirrored back ([`Pose::mirrored`]; β is kept, the body
/// model's shape space being left-right symmetric).
pub fn regression_starts(
    model: &ScapeModel,
    reg: &Regressor,
    setting: &Setting,
    views: &[View],
    height_m: f64,
) -> Result<Regressed> {
    let features_of = |views: &[View]| {
        let pairs: Vec<(&bodyshape_synth::Camera, &[u8])> =
            views.iter().map(|v| (&v.camera, v.mask.as_slice())).collect();
        mask_features(&pairs)
    };
    let names: Vec<String> = views.iter().map(|v| v.name.clone()).collect();
    let label = names.join(" and ");
    let features = features_of(views).with_context(|| format!("features of the {label} mask"))?;
    let directions: Vec<(String, Vector3<f64>)> =
        names.iter().cloned().zip(features.ground.iter().map(|g| g.toward_camera)).collect();
    let mirrored = seen_mirrored(&directions);
    let off_rig = directions
        .iter()
        .filter_map(|(name, d)| {
            let t = trained_direction(name)?;
            let t = if mirrored { Vector3::new(-t.x, t.y, t.z) } else { t };
            let degrees = d.dot(&t).clamp(-1.0, 1.0).acos().to_degrees();
            (degrees > 30.0).then(|| (name.clone(), degrees))
        })
        .collect();
    let (k, joints) = (model.components(), model.body.skeleton.len());
    let regress = |views: &[View], features: &bodyshape_features::extract::MaskFeatures| {
        let rig = Rig { views: views.iter().map(|v| (v.name.clone(), v.camera.clone())).collect() };
        refinement_starts(reg, &setting.features(&features.values, &rig, height_m), k, joints, &ground_offset(features))
    };
    if !mirrored {
        return Ok(Regressed { starts: regress(views, &features), mirrored, off_rig });
    }
    let mirror_views: Vec<View> = views
        .iter()
        .map(|v| View {
            name: v.name.clone(),
            camera: v.camera.mirrored(),
            mask: bodyshape_synth::camera::mirror_image_columns(&v.mask, v.camera.width as usize),
            photo: None,
        })
        .collect();
    let features = features_of(&mirror_views).with_context(|| format!("features of the mirrored {label} mask"))?;
    let starts = regress(&mirror_views, &features)
        .into_iter()
        .map(|start| mirrored_start(model, start))
        .collect::<Result<_>>()?;
    Ok(Regressed { starts, mirrored, off_rig })
}

/// A start `(β [K], pose)` regressed from mirrored views, mirrored back: β kept (the
/// shape space is left-right symmetric), the pose [`Pose::mirrored`] about β's rest root.
pub fn mirrored_start(model: &ScapeModel, (beta, pose): (Vec<f64>, Pose)) -> Result<(Vec<f64>, Pose)> {
    let rest_root = model.body(&beta, &Pose::rest(model.body.skeleton.len())).joints[0];
    let pose = pose.mirrored(&model.body.skeleton, rest_root).map_err(anyhow::Error::msg)?;
    Ok((beta, pose))
}

/// A [`targets`] vector (absolute, `[K + 3J + 3]`) regressed from mirrored views,
/// mirrored back ([`mirrored_start`]).
pub fn mirrored_targets(model: &ScapeModel, t: &[f64]) -> Result<Vec<f64>> {
    let (k, joints) = (model.components(), model.body.skeleton.len());
    let (beta, pose) = mirrored_start(model, split_targets(t, k, joints))?;
    let mut out = beta;
    out.extend(pose.axis_angle.iter().flat_map(|a| [a.x, a.y, a.z]));
    out.extend(pose.root_translation.iter());
    Ok(out)
}

/// β and pose out of a [`targets`] vector.
pub fn split_targets(t: &[f64], components: usize, joints: usize) -> (Vec<f64>, Pose) {
    let mut pose = Pose::rest(joints);
    for (j, a) in pose.axis_angle.iter_mut().enumerate() {
        let k = components + 3 * j;
        if k + 2 < t.len() {
            *a = Vector3::new(t[k], t[k + 1], t[k + 2]);
        }
    }
    let r = components + 3 * joints;
    if r + 2 < t.len() {
        pose.root_translation = Vector3::new(t[r], t[r + 1], t[r + 2]);
    }
    (t[..components.min(t.len())].to_vec(), pose)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_side_camera_at_minus_x_is_seen_mirrored() {
        let d = |name: &str, x: f64, z: f64| (name.to_string(), Vector3::new(x, 0.0, z).normalize());
        assert!(!seen_mirrored(&[d("front", 0.0, 1.0), d("side", 1.0, 0.0)]));
        assert!(seen_mirrored(&[d("front", 0.0, 1.0), d("side", -1.0, 0.0)]));
        // A slightly off side camera still reads as its nearer image.
        assert!(seen_mirrored(&[d("front", 0.1, 1.0), d("side", -1.0, 0.3)]));
        assert!(!seen_mirrored(&[d("front", -0.2, 1.0), d("side", 1.0, -0.3)]));
        // The front view alone (and views the training rig does not name) decide nothing.
        assert!(!seen_mirrored(&[d("front", 0.0, 1.0)]));
        assert!(!seen_mirrored(&[d("back", 0.0, -1.0)]));
    }
}
