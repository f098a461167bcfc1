//! Semantic edits of a fitted shape: move β along the semantic map's height and mass
//! directions (β = M [height, mass, gender, 1]ᵀ, "regress from semantic parameters to
//! PCA coefficients") and solve, by Newton steps on the measured body, for the step
//! that gives the asked change of height, mass or waist girth in the standard
//! measurement pose.

use bodyshape_body::Pose;
use bodyshape_geometry::Mesh;
use bodyshape_measure::measure_body;
use bodyshape_scape::ScapeModel;
use nalgebra::{Matrix2, Vector2};

/// The density (kg/L) the semantic map's masses were measured at.
const MAP_DENSITY_KG_PER_L: f64 = bodyshape_measure::DEFAULT_DENSITY_KG_PER_L;

/// An asked change (deltas; `None` = not asked).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Change {
    pub mass_kg: Option<f64>,
    pub height_m: Option<f64>,
    pub waist_m: Option<f64>,
}

/// The quantities an edit controls, measured on the standard-pose body.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Measured {
    pub height_m: f64,
    pub mass_kg: f64,
    pub waist_m: f64,
}

/// An edited shape.
#[derive(Clone, Debug)]
pub struct Edit {
    /// Edited shape coefficients `[K]`.
    pub beta: Vec<f64>,
    pub before: Measured,
    pub after: Measured,
    /// Newton iterations used.
    pub iterations: usize,
}

/// Why an edit cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum EditError {
    #[error("no change asked for: give a mass, height or waist change")]
    Empty,
    #[error("{0} is not a finite number")]
    NotFinite(&'static str),
    #[error(
        "give a mass change or a waist change, not both: both move the body along the semantic map's mass direction"
    )]
    MassAndWaist,
    #[error(
        "{quantity} would be {value:.3} {unit}, outside the range the semantic map was learned on ({lo:.3}–{hi:.3} {unit}): from this body the {quantity} change must lie in {min_change:+.3} … {max_change:+.3} {unit}"
    )]
    OutOfRange {
        quantity: &'static str,
        unit: &'static str,
        value: f64,
        lo: f64,
        hi: f64,
        min_change: f64,
        max_change: f64,
    },
    #[error(
        "the changed body would be {distance:.2} from the average body shape (shape-prior units), beyond the limit of {limit:.2} (where 99.9% of the learned bodies lie, or this body's own distance + 1): from this body {allowed}"
    )]
    OutsidePrior { distance: f64, limit: f64, allowed: String },
    #[error("cannot measure the body: {0}")]
    Measure(String),
    #[error("the edit did not reach the asked change (still {0:.4} off after {1} Newton steps)")]
    NoConvergence(f64, usize),
}

/// The body of shape β in the standard measurement pose (A-pose, standing).
pub fn standard_body(model: &ScapeModel, beta: &[f64]) -> Mesh {
    let joints = model.body.joints(&model.rest_vertices(beta));
    let pose = Pose::named("a-pose", &model.body.skeleton, &joints).unwrap_or_else(|_| Pose::rest(joints.len()));
    model.body(beta, &pose).mesh
}

/// Height (m), mass (kg at `density` kg/L) and waist girth (m) of shape β.
pub fn measured(model: &ScapeModel, beta: &[f64], density: f64) -> Result<Measured, EditError> {
    let m = measure_body(&standard_body(model, beta), &model.body, density)
        .map_err(|e| EditError::Measure(e.to_string()))?;
    let waist_m = m.waist_circ_m.ok_or_else(|| EditError::Measure("no waist girth on this body".into()))?;
    Ok(Measured { height_m: m.height_m, mass_kg: m.mass_kg, waist_m })
}

/// Mahalanobis distance `√((β − μ)ᵀ Σ⁻¹ (β − μ))` of β under the PCA shape prior
/// (whitened units; the training bodies' distances follow roughly χ with K degrees of
/// freedom). NaN if the prior covariance is singular.
pub fn prior_distance(model: &ScapeModel, beta: &[f64]) -> f64 {
    let k = model.components();
    let cov = nalgebra::DMatrix::from_row_slice(k, k, &model.shape.prior_covariance);
    let d = nalgebra::DVector::from_iterator(
        k,
        (0..k).map(|i| beta.get(i).copied().unwrap_or(0.0) - model.shape.prior_mean[i]),
    );
    match cov.cholesky() {
        Some(c) => d.dot(&c.solve(&d)).sqrt(),
        None => f64::NAN,
    }
}

/// The prior distance the learned bodies stay within: √ of the 99.9% quantile of χ²
/// with K degrees of freedom (Wilson–Hilferty), e.g. 7.64 for K = 29.
pub fn prior_limit(components: usize) -> f64 {
    let k = components.max(1) as f64;
    let z = 3.090; // standard normal 99.9% quantile
    let a = 2.0 / (9.0 * k);
    (k * (1.0 - a + z * a.sqrt()).powi(3)).sqrt()
}

/// Scales `s` with `d(β_old + s Δβ) = limit` (in whitened units), lowest and highest;
/// None if even s = 0 is beyond.
fn prior_scale_range(model: &ScapeModel, beta_old: &[f64], beta_new: &[f64], limit: f64) -> Option<(f64, f64)> {
    let k = model.components();
    let cov = nalgebra::DMatrix::from_row_slice(k, k, &model.shape.prior_covariance);
    let l = cov.cholesky()?;
    let w0 = l.l().solve_lower_triangular(&nalgebra::DVector::from_iterator(
        k,
        (0..k).map(|i| beta_old.get(i).copied().unwrap_or(0.0) - model.shape.prior_mean[i]),
    ))?;
    let w1 = l.l().solve_lower_triangular(&nalgebra::DVector::from_iterator(
        k,
        (0..k).map(|i| beta_new.get(i).copied().unwrap_or(0.0) - beta_old.get(i).copied().unwrap_or(0.0)),
    ))?;
    let (a, b, c) = (w1.dot(&w1), w0.dot(&w1), w0.dot(&w0) - limit * limit);
    let disc = b * b - a * c;
    if a <= 0.0 || disc < 0.0 {
        return None;
    }
    Some(((-b - disc.sqrt()) / a, (-b + disc.sqrt()) / a))
}

/// `β + a_h d_h + a_m d_m`: a step along the semantic height and mass directions.
fn stepped(beta: &[f64], d_height: &[f64], d_mass: &[f64], a: Vector2<f64>) -> Vec<f64> {
    beta.iter().zip(d_height).zip(d_mass).map(|((b, h), m)| b + a.x * h + a.y * m).collect()
}

/// Checks that `before + change` stays in the map's training range `(lo, hi)`.
fn in_range(
    quantity: &'static str,
    unit: &'static str,
    before: f64,
    change: f64,
    range: (f64, f64),
) -> Result<(), EditError> {
    let value = before + change;
    if value < range.0 || value > range.1 {
        return Err(EditError::OutOfRange {
            quantity,
            unit,
            value,
            lo: range.0,
            hi: range.1,
            min_change: range.0 - before,
            max_change: range.1 - before,
        });
    }
    Ok(())
}

/// The shape that measures `change` relative to β (mass at `density` kg/L).
///
/// Unknowns: steps `a = (a_h, a_m)` along the map's height and mass directions. Two
/// targets: height (kept when not asked) and mass or waist (mass kept when neither is
/// asked). Newton steps with a finite-difference Jacobian, to 0.5 mm, 0.05 kg, 0.5 mm.
pub fn edit_shape(model: &ScapeModel, beta: &[f64], change: Change, density: f64) -> Result<Edit, EditError> {
    for (name, v) in
        [("mass change", change.mass_kg), ("height change", change.height_m), ("waist change", change.waist_m)]
    {
        if v.is_some_and(|x| !x.is_finite()) {
            return Err(EditError::NotFinite(name));
        }
    }
    if change.mass_kg.is_none() && change.height_m.is_none() && change.waist_m.is_none() {
        return Err(EditError::Empty);
    }
    if change.mass_kg.is_some() && change.waist_m.is_some() {
        return Err(EditError::MassAndWaist);
    }
    let before = measured(model, beta, density)?;
    let ranges = &model.semantic.ranges;
    let mass_range = (ranges[1].0 * density / MAP_DENSITY_KG_PER_L, ranges[1].1 * density / MAP_DENSITY_KG_PER_L);
    let dh = change.height_m.unwrap_or(0.0);
    in_range("height", "m", before.height_m, dh, ranges[0])?;
    if let Some(dm) = change.mass_kg {
        in_range("mass", "kg", before.mass_kg, dm, mass_range)?;
    }
    let use_waist = change.waist_m.is_some();
    let target = Vector2::new(
        before.height_m + dh,
        if use_waist {
            before.waist_m + change.waist_m.unwrap_or(0.0)
        } else {
            before.mass_kg + change.mass_kg.unwrap_or(0.0)
        },
    );
    let tolerance = Vector2::new(5e-4, if use_waist { 5e-4 } else { 0.05 });
    let (d_height, d_mass) = (model.semantic.direction(0), model.semantic.direction(1));
    let value = |m: &Measured| Vector2::new(m.height_m, if use_waist { m.waist_m } else { m.mass_kg });
    let evaluate = |a: Vector2<f64>| -> Result<Measured, EditError> {
        measured(model, &stepped(beta, &d_height, &d_mass, a), density)
    };
    // Jacobian of (height, mass|waist) in (a_h, a_m), by forward differences at a = 0.
    let (step_h, step_m) = (0.02, 2.0);
    let f0 = value(&before);
    let fh = value(&evaluate(Vector2::new(step_h, 0.0))?);
    let fm = value(&evaluate(Vector2::new(0.0, step_m))?);
    let jacobian = Matrix2::from_columns(&[(fh - f0) / step_h, (fm - f0) / step_m]);
    let inverse = jacobian
        .try_inverse()
        .ok_or_else(|| EditError::Measure("the semantic directions do not change this body".into()))?;
    let mut a = inverse * (target - f0);
    let mut after = evaluate(a)?;
    let mut iterations = 1;
    while iterations < 8 {
        let residual = target - value(&after);
        if residual.x.abs() < tolerance.x && residual.y.abs() < tolerance.y {
            break;
        }
        a += inverse * residual;
        after = evaluate(a)?;
        iterations += 1;
    }
    let residual = target - value(&after);
    if residual.x.abs() >= tolerance.x || residual.y.abs() >= tolerance.y {
        return Err(EditError::NoConvergence(residual.amax(), iterations));
    }
    if use_waist {
        in_range("mass", "kg", before.mass_kg, after.mass_kg - before.mass_kg, mass_range)?;
    }
    let edited = stepped(beta, &d_height, &d_mass, a);
    // Jointly, too: a short person made very heavy leaves the learned bodies even when
    // height and mass each stay in range.
    // (A fit already outside them may move by one more unit.)
    let (d_before, d_after) = (prior_distance(model, beta), prior_distance(model, &edited));
    let learned = prior_limit(model.components());
    let limit = if d_before <= learned { learned } else { d_before + 1.0 };
    if d_after > limit {
        let allowed = match prior_scale_range(model, beta, &edited, limit) {
            Some((lo, hi)) => {
                [("mass", change.mass_kg, "kg"), ("height", change.height_m, "m"), ("waist", change.waist_m, "m")]
                    .iter()
                    .filter_map(|&(q, v, unit)| {
                        v.map(|v| {
                            let (x, y) = (lo * v, hi * v);
                            format!("the {q} change must lie in about {:+.3} … {:+.3} {unit}", x.min(y), x.max(y))
                        })
                    })
                    .collect::<Vec<_>>()
                    .join(", ")
            }
            None => "no change in this direction stays within them".into(),
        };
        return Err(EditError::OutsidePrior { distance: d_after, limit, allowed });
    }
    Ok(Edit { beta: edited, before, after, iterations })
}
