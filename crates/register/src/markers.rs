//! Marker files: known template points and where they are on the scan.
//!
//! ```json
//! { "markers": [ { "landmark": "crown", "point": [0.01, 1.74, 0.02] },
//!                { "vertex": 4521,      "point": [0.18, 0.95, 0.07] } ] }
//! ```
//! A marker names a landmark of the body model (`bodyshape` lists them in its errors)
//! or a template vertex index; `point` is on the scan, meters, the scan's frame.

use bodyshape_body::BodyModel;
use nalgebra::Vector3;
use serde_json::Value;

/// Fewest markers a registration needs (a similarity from fewer is not determined).
pub const MIN_MARKERS: usize = 4;

/// One marker: template vertex ↔ scan point (m).
#[derive(Clone, Debug, PartialEq)]
pub struct Marker {
    pub vertex: u32,
    pub point: Vector3<f64>,
}

/// Why a marker file cannot be used.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MarkerError {
    #[error("not valid JSON: {0}")]
    Json(String),
    #[error("needs a \"markers\" list")]
    NoList,
    #[error("marker {index}: {problem}")]
    Marker { index: usize, problem: String },
    #[error("{count} markers; registration needs at least {MIN_MARKERS} (not all on one line)")]
    TooFew { count: usize },
}

/// Parses a marker file against the body model's landmarks and vertex count.
pub fn parse(text: &str, body: &BodyModel) -> Result<Vec<Marker>, MarkerError> {
    let json: Value = serde_json::from_str(text).map_err(|e| MarkerError::Json(e.to_string()))?;
    let list = match &json {
        Value::Array(a) => a,
        Value::Object(o) => o.get("markers").and_then(Value::as_array).ok_or(MarkerError::NoList)?,
        _ => return Err(MarkerError::NoList),
    };
    let mut out = Vec::with_capacity(list.len());
    for (index, m) in list.iter().enumerate() {
        let bad = |problem: String| MarkerError::Marker { index, problem };
        let vertex = match (m.get("landmark"), m.get("vertex")) {
            (Some(Value::String(name)), None) => {
                let known: Vec<&str> = body.landmarks.iter().map(|l| l.name.as_str()).collect();
                body.landmark(name)
                    .and_then(|v| v.first().copied())
                    .ok_or_else(|| bad(format!("unknown landmark '{name}' (known: {})", known.join(", "))))?
            }
            (None, Some(v)) => {
                let i = v.as_u64().ok_or_else(|| bad(format!("\"vertex\" must be a vertex index, got {v}")))?;
                if i as usize >= body.vertex_count() {
                    return Err(bad(format!("vertex {i} is out of range (the template has {})", body.vertex_count())));
                }
                i as u32
            }
            _ => return Err(bad("needs exactly one of \"landmark\" (a name) or \"vertex\" (an index)".into())),
        };
        let p = m
            .get("point")
            .and_then(Value::as_array)
            .filter(|a| a.len() == 3)
            .ok_or_else(|| bad("\"point\" must be [x, y, z] in meters".into()))?;
        let mut point = Vector3::zeros();
        for (k, c) in p.iter().enumerate() {
            point[k] = c
                .as_f64()
                .filter(|c| c.is_finite())
                .ok_or_else(|| bad(format!("\"point\" coordinate {k} is not a finite number")))?;
        }
        out.push(Marker { vertex, point });
    }
    if out.len() < MIN_MARKERS || spread(&out) < 0.05 {
        return Err(MarkerError::TooFew { count: out.len() });
    }
    Ok(out)
}

/// Second-largest principal extent of the marker points (m): near zero when they all
/// lie on a line.
fn spread(markers: &[Marker]) -> f64 {
    let n = markers.len().max(1) as f64;
    let c = markers.iter().map(|m| m.point).sum::<Vector3<f64>>() / n;
    let cov = markers.iter().map(|m| (m.point - c) * (m.point - c).transpose()).sum::<nalgebra::Matrix3<f64>>() / n;
    let mut e: Vec<f64> = nalgebra::SymmetricEigen::new(cov).eigenvalues.iter().map(|x| x.max(0.0).sqrt()).collect();
    e.sort_by(f64::total_cmp);
    e[1]
}

/// The JSON of markers (the layout [`parse`] reads), template vertices by index.
pub fn to_json(markers: &[Marker]) -> Value {
    serde_json::json!({
        "markers": markers
            .iter()
            .map(|m| serde_json::json!({ "vertex": m.vertex, "point": [m.point.x, m.point.y, m.point.z] }))
            .collect::<Vec<_>>()
    })
}
