//! Anatomical landmarks, found once on the template and stored as vertex sets, so
//! they travel with the topology to every body the model makes.
//!
//! Each rule uses the template's rest joints and body parts (dominant skinning joint)
//! and is documented in `docs/measurements.md`:
//! - `crotch`: lowest midline vertex of the pelvis between the legs;
//! - `bust_l`/`bust_r`: most anterior chest vertex on each side (nipple / bust point);
//! - `waist_front`: midline front vertex at the torso's narrowest level between the
//!   hip joints and the bust points (natural waist);
//! - `buttock_l`/`buttock_r`: most posterior vertex of each buttock;
//! - `acromion_l`/`acromion_r`: lateral tip of the shoulder's top (max of `y + ½|x|` above the shoulder joint);
//! - `elbow_l`/`elbow_r`: surface vertex nearest the elbow joint on the back of the arm (olecranon);
//! - `wrist_l`/`wrist_r`: surface vertex nearest the wrist joint (ulnar side, styloid);
//! - `crown`: highest vertex of the head.

use crate::model::{BodyModel, Landmark};
use nalgebra::Vector3;

fn argbest(candidates: impl Iterator<Item = usize>, score: impl Fn(usize) -> f64) -> Option<u32> {
    candidates.map(|i| (i, score(i))).max_by(|a, b| a.1.total_cmp(&b.1)).map(|(i, _)| i as u32)
}

/// Landmarks of the model's template (see the module doc).
pub fn find_landmarks(model: &BodyModel) -> Vec<Landmark> {
    let v = model.template.vertices_f64();
    let joints = model.joints(&v);
    let part = |i: usize| model.skeleton.names[model.skin.dominant(i)].as_str();
    let jp = |n: &str| model.skeleton.index(n).map(|j| joints[j]).unwrap_or_else(Vector3::zeros);
    let all = || 0..v.len();
    let torso = |p: &str| matches!(p, "pelvis" | "spine_lower" | "spine_upper");
    let mut out = Vec::new();
    let mut push = |name: &str, idx: Option<u32>| {
        if let Some(i) = idx {
            out.push(Landmark { name: name.to_string(), vertices: vec![i] });
        }
    };

    let hip_y = jp("hip_l").y;
    let crotch = argbest(all().filter(|&i| v[i].x.abs() < 2e-3 && v[i].y < hip_y && part(i) == "pelvis"), |i| -v[i].y);
    push("crotch", crotch);

    let shoulder_y = jp("shoulder_l").y;
    let bust = |sign: f64| {
        argbest(
            all().filter(|&i| {
                let x = v[i].x * sign;
                torso(part(i)) && (0.04..0.16).contains(&x) && v[i].y < shoulder_y - 0.05 && v[i].y > shoulder_y - 0.30
            }),
            |i| v[i].z,
        )
    };
    let (bust_l, bust_r) = (bust(1.0), bust(-1.0));
    push("bust_l", bust_l);
    push("bust_r", bust_r);

    // Natural waist: narrowest torso width (x extent) in 5 mm bands between hips and bust.
    if let (Some(bl), Some(br)) = (bust_l, bust_r) {
        let top = 0.5 * (v[bl as usize].y + v[br as usize].y) - 0.05;
        let bottom = hip_y + 0.05;
        let mut best = (f64::INFINITY, bottom);
        let mut y = bottom;
        while y < top {
            let width = all()
                .filter(|&i| torso(part(i)) && (v[i].y - y).abs() < 0.0025)
                .map(|i| v[i].x.abs())
                .fold(0.0, f64::max);
            if width > 0.0 && width < best.0 {
                best = (width, y);
            }
            y += 0.005;
        }
        let waist = argbest(all().filter(|&i| v[i].x.abs() < 2e-3 && v[i].z > 0.0 && torso(part(i))), |i| {
            -(v[i].y - best.1).abs()
        });
        push("waist_front", waist);
    }

    let buttock = |sign: f64| {
        argbest(
            all().filter(|&i| {
                v[i].x * sign > 0.02
                    && v[i].y > crotch.map_or(hip_y - 0.1, |c| v[c as usize].y)
                    && v[i].y < hip_y + 0.1
                    && matches!(part(i), "pelvis" | "hip_l" | "hip_r")
            }),
            |i| -v[i].z,
        )
    };
    push("buttock_l", buttock(1.0));
    push("buttock_r", buttock(-1.0));

    for side in ["l", "r"] {
        let s = jp(&format!("shoulder_{side}"));
        // The lateral tip of the shoulder's top: highest point, favouring the lateral
        // side (surface normal about 27° out from vertical), above the shoulder joint.
        let acromion = argbest(
            all().filter(|&i| {
                let out = (v[i].x - s.x) * s.x.signum();
                (-0.03..0.06).contains(&out) && (v[i].z - s.z).abs() < 0.04 && v[i].y > s.y - 0.02
            }),
            |i| v[i].y + 0.5 * v[i].x.abs(),
        );
        push(&format!("acromion_{side}"), acromion);
        let e = jp(&format!("elbow_{side}"));
        let elbow = argbest(
            all().filter(|&i| (v[i].x - e.x).abs() < 0.03 && (v[i].y - e.y).abs() < 0.03 && v[i].z < e.z),
            |i| -v[i].z,
        );
        push(&format!("elbow_{side}"), elbow);
        let w = jp(&format!("wrist_{side}"));
        let wrist =
            argbest(all().filter(|&i| part(i) == format!("elbow_{side}") || part(i) == format!("wrist_{side}")), |i| {
                -(v[i] - w).norm()
            });
        push(&format!("wrist_{side}"), wrist);
    }
    push("crown", argbest(all().filter(|&i| part(i) == "head"), |i| v[i].y));
    out
}

/// The landmark names [`find_landmarks`] produces.
pub const LANDMARK_NAMES: [&str; 13] = [
    "crotch",
    "bust_l",
    "bust_r",
    "waist_front",
    "buttock_l",
    "buttock_r",
    "acromion_l",
    "elbow_l",
    "wrist_l",
    "acromion_r",
    "elbow_r",
    "wrist_r",
    "crown",
];

/// `count` template vertices spread over the body to serve as registration markers:
/// the named landmarks first, then farthest-point sampling over the template (each
/// next vertex the one farthest from all chosen so far). Deterministic.
pub fn marker_vertices(model: &BodyModel, count: usize) -> Vec<u32> {
    let v = model.template.vertices_f64();
    if v.is_empty() {
        return Vec::new();
    }
    let mut chosen: Vec<u32> = model.landmarks.iter().filter_map(|l| l.vertices.first().copied()).collect();
    chosen.truncate(count);
    if chosen.is_empty() {
        chosen.push(0);
    }
    let mut nearest = vec![f64::INFINITY; v.len()];
    let relax = |c: u32, nearest: &mut Vec<f64>| {
        let p = v[c as usize];
        for (d, q) in nearest.iter_mut().zip(&v) {
            *d = d.min((q - p).norm());
        }
    };
    for &c in &chosen {
        relax(c, &mut nearest);
    }
    while chosen.len() < count.min(v.len()) {
        let Some(next) = argbest(0..v.len(), |i| nearest[i]) else { break };
        chosen.push(next);
        relax(next, &mut nearest);
    }
    chosen
}
