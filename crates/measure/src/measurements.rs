//! The measurement set of `docs/measurements.md`, taken on a body in the model's
//! topology in the standard measurement pose (A-pose, standing on y = 0).

use crate::girth::{Plane, convex_hull, perimeter, section_points};
use bodyshape_body::BodyModel;
use bodyshape_geometry::topology::{ClosedError, check_closed};
use bodyshape_geometry::{Mesh, mesh::signed_volume};
use nalgebra::Vector3;
use serde::Serialize;

/// Default body density: 985 kg/m³ = 0.985 kg/L (always reported with the mass).
pub const DEFAULT_DENSITY_KG_PER_L: f64 = 0.985;

/// Why a measurement cannot be taken.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MeasureError {
    #[error("volume needs a closed mesh: {0}")]
    Open(#[from] ClosedError),
    #[error("mesh encloses a non-positive volume ({0:.6} m³): faces point inwards or the mesh is degenerate")]
    NonPositiveVolume(f64),
    #[error("density must be a positive number of kg per litre, got {0}")]
    Density(f64),
}

/// Why a mesh is not a standing body in this project's frame (CONVENTIONS.md: meters,
/// y up), though it may be a closed mesh.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum BodyFrameError {
    #[error(
        "the mesh is {height:.3} units tall along y but {length:.3} along {axis}: bodyshape reads bodies standing y up (CONVENTIONS.md); {fix}"
    )]
    NotUpright { height: f64, length: f64, axis: char, fix: &'static str },
    #[error(
        "the mesh is {height:.0} units tall: it looks like it is in {unit}; bodyshape reads meters (divide the coordinates by {divisor})"
    )]
    Units { height: f64, unit: &'static str, divisor: u32 },
    #[error("the mesh is {height:.3} m tall: not a person in meters ({MIN_BODY_HEIGHT_M}–{MAX_BODY_HEIGHT_M} m)")]
    Implausible { height: f64 },
}

/// Statures (m) [`check_standing_body`] accepts: a toddler to past the tallest adult.
pub const MIN_BODY_HEIGHT_M: f64 = 0.5;
pub const MAX_BODY_HEIGHT_M: f64 = 2.8;

/// How much longer than its height (y extent) a mesh may be along x or z and still
/// be taken as standing: a T-pose's arm span is about its height, a sitting body's
/// depth under it; a z-up body is 3–5× longer along z than along y.
const UPRIGHT_RATIO_MAX: f64 = 1.5;

/// Checks that `mesh` (vertices `[V]`) is a body standing y up in meters, as the
/// measurement definitions assume: not lying along x or z (a z-up or x-up file) and
/// between [`MIN_BODY_HEIGHT_M`] and [`MAX_BODY_HEIGHT_M`] tall, else the likely units.
pub fn check_standing_body(mesh: &Mesh) -> Result<(), BodyFrameError> {
    let (lo, hi) = mesh.bounds();
    let extent = hi - lo;
    let height = extent.y;
    let (length, axis) = if extent.x >= extent.z { (extent.x, 'x') } else { (extent.z, 'z') };
    if length > UPRIGHT_RATIO_MAX * height {
        let fix = if axis == 'z' {
            "a z-up mesh reads as (x, y, z) → (x, z, −y)"
        } else {
            "an x-up mesh reads as (x, y, z) → (−y, x, z)"
        };
        return Err(BodyFrameError::NotUpright { height, length, axis, fix });
    }
    if height > 100.0 * MAX_BODY_HEIGHT_M {
        return Err(BodyFrameError::Units { height, unit: "millimetres", divisor: 1000 });
    }
    if height > 10.0 * MAX_BODY_HEIGHT_M {
        return Err(BodyFrameError::Units { height, unit: "centimetres", divisor: 100 });
    }
    if !(MIN_BODY_HEIGHT_M..=MAX_BODY_HEIGHT_M).contains(&height) {
        return Err(BodyFrameError::Implausible { height });
    }
    Ok(())
}

/// Enclosed volume (m³) of a closed, outward-oriented mesh (divergence theorem).
pub fn volume(mesh: &Mesh) -> Result<f64, MeasureError> {
    check_closed(mesh)?;
    let v = signed_volume(mesh);
    if v <= 0.0 {
        return Err(MeasureError::NonPositiveVolume(v));
    }
    Ok(v)
}

/// Every measurement, in meters, litres and kilograms (key names of CONVENTIONS.md).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Measurements {
    pub height_m: f64,
    pub volume_l: f64,
    pub mass_kg: f64,
    pub density_kg_per_l: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub chest_circ_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub waist_circ_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hip_circ_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub neck_circ_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub upper_arm_circ_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub thigh_circ_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inseam_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shoulder_breadth_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub arm_length_m: Option<f64>,
    pub warnings: Vec<String>,
}

/// Stature (m): vertical extent of the standing body, floor to crown (ISO 8559-1 5.1.1).
pub fn stature(mesh: &Mesh) -> f64 {
    let (lo, hi) = mesh.bounds();
    hi.y - lo.y
}

/// Tape girth (m): perimeter of the convex hull of a plane section, over the
/// triangles `keep` selects and, if `radius` is given, the section points within it
/// of the plane's point.
pub fn tape_girth(mesh: &Mesh, plane: &Plane, keep: impl Fn(usize) -> bool, radius: Option<f64>) -> Option<f64> {
    let mut pts = section_points(mesh, plane, keep);
    if let Some(r) = radius {
        pts.retain(|p| p.norm() <= r);
    }
    if pts.len() < 3 {
        return None;
    }
    Some(perimeter(&convex_hull(&pts)))
}

/// Measures a body in the model's topology (standard pose, feet on y = 0).
///
/// `density_kg_per_l` converts volume to mass. Girths use landmark vertex sets of the
/// model and body parts (dominant skinning joints) to keep arms out of torso girths.
pub fn measure_body(mesh: &Mesh, model: &BodyModel, density_kg_per_l: f64) -> Result<Measurements, MeasureError> {
    let mut m = measure_any(mesh, density_kg_per_l)?;
    if mesh.vertices.len() != model.vertex_count() || mesh.triangles != model.template.triangles {
        let topology = format!(
            "mesh is not in the body model's topology ({} vertices, {} triangles; expected {} and {})",
            mesh.vertices.len(),
            mesh.triangles.len(),
            model.vertex_count(),
            model.template.triangles.len()
        );
        let fraction = template_waist_fraction(model);
        match crate::shape_girths::shape_girths(mesh, fraction) {
            Some(g) => {
                (m.chest_circ_m, m.waist_circ_m, m.hip_circ_m) = (Some(g.chest_m), Some(g.waist_m), Some(g.hip_m));
                m.warnings.push(format!(
                    "{topology}: chest, waist and hip girths come from its shape alone (levels {:.3}, {:.3} and {:.3} m from the torso's profile, docs/measurements.md), the other girths and lengths need landmarks and are not measured",
                    g.chest_level_m, g.waist_level_m, g.hip_level_m
                ));
            }
            None => m.warnings.push(format!(
                "{topology}, and no torso was found around its vertical axis (a body standing on its lowest point, y up, arms clear of the torso): only height, volume and mass are measured"
            )),
        }
        return Ok(m);
    }
    let v = mesh.vertices_f64();
    let joints = model.joints(&v);
    let floor = mesh.bounds().0.y;
    let joint = |n: &str| model.skeleton.index(n).map(|j| joints[j]);
    let landmark = |n: &str| -> Option<Vector3<f64>> {
        let set = model.landmark(n)?;
        (!set.is_empty()).then(|| set.iter().map(|&i| v[i as usize]).sum::<Vector3<f64>>() / set.len() as f64)
    };
    let part_of_triangle = |t: usize| -> [&str; 3] {
        let tri = mesh.triangles[t];
        tri.map(|i| model.skeleton.names[model.skin.dominant(i as usize)].as_str())
    };
    let in_parts =
        |allowed: &'static [&'static str]| move |t: usize| part_of_triangle(t).iter().all(|p| allowed.contains(p));
    const TORSO: &[&str] = &["pelvis", "spine_lower", "spine_upper"];
    const TORSO_LEGS: &[&str] = &["pelvis", "spine_lower", "spine_upper", "hip_l", "hip_r"];

    let mid = |a: Option<Vector3<f64>>, b: Option<Vector3<f64>>| Some((a? + b?) * 0.5);
    let mut warn = |name: &str| m.warnings.push(format!("{name} could not be measured on this mesh"));

    // Chest: horizontal, at the bust points, torso only.
    let chest = mid(landmark("bust_l"), landmark("bust_r"))
        .and_then(|b| tape_girth(mesh, &Plane::horizontal(b.y), in_parts(TORSO), None));
    // Waist: horizontal at the natural-waist landmark, torso only.
    let waist = landmark("waist_front").and_then(|w| tape_girth(mesh, &Plane::horizontal(w.y), in_parts(TORSO), None));
    // Hip: horizontal at the buttocks' greatest protrusion, torso and thighs, no arms.
    let hip = mid(landmark("buttock_l"), landmark("buttock_r"))
        .and_then(|b| tape_girth(mesh, &Plane::horizontal(b.y), in_parts(TORSO_LEGS), None));
    // Neck: perpendicular to the neck axis, halfway from the neck joint to the head joint.
    let neck = match (joint("neck"), joint("head")) {
        (Some(n), Some(h)) => {
            tape_girth(mesh, &Plane::new((n + h) * 0.5, h - n), in_parts(&["neck", "head", "spine_upper"]), Some(0.12))
        }
        _ => None,
    };
    // Upper arm (left): perpendicular to the arm, halfway from acromion to elbow.
    let upper_arm = match (landmark("acromion_l"), landmark("elbow_l"), joint("shoulder_l"), joint("elbow_l")) {
        (Some(a), Some(e), Some(js), Some(je)) => {
            tape_girth(mesh, &Plane::new((a + e) * 0.5, je - js), in_parts(&["shoulder_l", "clavicle_l"]), Some(0.12))
        }
        _ => None,
    };
    // Thigh (left): horizontal, 2 cm below the crotch.
    let crotch = landmark("crotch");
    let thigh = crotch.and_then(|c| tape_girth(mesh, &Plane::horizontal(c.y - 0.02), in_parts(&["hip_l"]), None));
    let inseam = crotch.map(|c| c.y - floor);
    let shoulder = match (landmark("acromion_l"), landmark("acromion_r")) {
        (Some(l), Some(r)) => Some((l - r).norm()),
        _ => None,
    };
    let arm = match (landmark("acromion_l"), landmark("elbow_l"), landmark("wrist_l")) {
        (Some(a), Some(e), Some(w)) => Some((e - a).norm() + (w - e).norm()),
        _ => None,
    };
    for (name, value) in [
        ("chest girth", chest),
        ("waist girth", waist),
        ("hip girth", hip),
        ("neck girth", neck),
        ("upper-arm girth", upper_arm),
        ("thigh girth", thigh),
        ("inseam", inseam),
        ("shoulder breadth", shoulder),
        ("arm length", arm),
    ] {
        if value.is_none() {
            warn(name);
        }
    }
    m.chest_circ_m = chest;
    m.waist_circ_m = waist;
    m.hip_circ_m = hip;
    m.neck_circ_m = neck;
    m.upper_arm_circ_m = upper_arm;
    m.thigh_circ_m = thigh;
    m.inseam_m = inseam;
    m.shoulder_breadth_m = shoulder;
    m.arm_length_m = arm;
    Ok(m)
}

/// Where the template in the measurement pose (A-pose, DQS) has its waist landmark
/// between its hip and chest levels ([`crate::shape_girths::waist_fraction`]); 0.68
/// for the default body model, used too if the model's landmarks are missing.
fn template_waist_fraction(model: &BodyModel) -> f64 {
    let joints = model.joints(&model.template.vertices_f64());
    bodyshape_body::Pose::named("a-pose", &model.skeleton, &joints)
        .ok()
        .and_then(|pose| {
            let body = model.body(&bodyshape_body::Phenotype::default(), &pose, bodyshape_body::Skinning::Dqs);
            crate::shape_girths::waist_fraction(model, &body.mesh.vertices_f64())
        })
        .unwrap_or(0.68)
}

/// Height, volume and mass of any closed mesh.
pub fn measure_any(mesh: &Mesh, density_kg_per_l: f64) -> Result<Measurements, MeasureError> {
    if !(density_kg_per_l.is_finite() && density_kg_per_l > 0.0) {
        return Err(MeasureError::Density(density_kg_per_l));
    }
    let volume_l = volume(mesh)? * 1000.0;
    Ok(Measurements {
        height_m: stature(mesh),
        volume_l,
        mass_kg: volume_l * density_kg_per_l,
        density_kg_per_l,
        chest_circ_m: None,
        waist_circ_m: None,
        hip_circ_m: None,
        neck_circ_m: None,
        upper_arm_circ_m: None,
        thigh_circ_m: None,
        inseam_m: None,
        shoulder_breadth_m: None,
        arm_length_m: None,
        warnings: Vec::new(),
    })
}
impl Measurements {
    /// The measurements for people: one line each (name, value, unit), then one
    /// line per warning (`warning: …`).
    pub fn text_table(&self) -> String {
        let mut out = format!("{:<20} {:>10}\n", "measurement", "value");
        let mut row = |name: &str, v: Option<f64>, unit: &str| {
            if let Some(v) = v {
                out.push_str(&format!("{name:<20} {v:>10.3} {unit}\n"));
            }
        };
        row("height", Some(self.height_m), "m");
        row("volume", Some(self.volume_l), "L");
        row("mass", Some(self.mass_kg), &format!("kg (density {} kg/L)", self.density_kg_per_l));
        row("chest girth", self.chest_circ_m, "m");
        row("waist girth", self.waist_circ_m, "m");
        row("hip girth", self.hip_circ_m, "m");
        row("neck girth", self.neck_circ_m, "m");
        row("upper-arm girth", self.upper_arm_circ_m, "m");
        row("thigh girth", self.thigh_circ_m, "m");
        row("inseam", self.inseam_m, "m");
        row("shoulder breadth", self.shoulder_breadth_m, "m");
        row("arm length", self.arm_length_m, "m");
        for w in &self.warnings {
            out.push_str(&format!("warning: {w}\n"));
        }
        out
    }
}
