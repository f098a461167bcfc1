//! Marker-guided non-rigid ICP (Allen et al. 2003, the notes' Eqs. 3.1–3.4), each
//! step solved as one sparse linear least-squares problem (the optimal-step
//! non-rigid ICP of Amberg et al. 2007).
//!
//! Every template vertex i carries an affine transform `X_i` (4 × 3, acting on the
//! homogeneous point `ṽ_i = [v_i − c; 1]`, c the template's centroid after the
//! similarity alignment). With correspondences fixed, the energy
//!
//! `E(X) = Σ_i w_i ‖X_iᵀ ṽ_i − u_i‖² + α² Σ_(i,j)∈edges ‖G (X_i − X_j)‖²_F + β² Σ_m ‖X_mᵀ ṽ_m − p_m‖²`
//!
//! (data, Eq. 3.2; smoothness, Eq. 3.3; markers, Eq. 3.4; `G = diag(1, 1, 1, γ)`) is
//! quadratic in X: its normal equations `N X = B` (4V × 4V, three right-hand sides)
//! are solved by sparse Cholesky, whose symbolic factorisation is computed once.
//! The stiffness α falls stage by stage (markers alone first, then shape, then
//! refinement); inside a stage correspondences and X alternate until X settles.
//! A template vertex whose closest scan point is too far, faces the other way or
//! lies on a hole's boundary gets `w_i = 0`, so the smoothness term fills holes with
//! the template's surface.

use crate::markers::Marker;
use crate::scan::{Scan, vertex_normals};
use bodyshape_body::BodyModel;
use bodyshape_geometry::Mesh;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::{Mat, Side};
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

/// One stage of the schedule.
#[derive(Clone, Debug)]
pub struct Stage {
    /// Stiffness α (dimensionless; the affine parts of neighbours are tied by α²).
    pub stiffness: f64,
    /// Marker weight β.
    pub marker_weight: f64,
    /// Whether the data term is on (the first stage fits the markers alone).
    pub data: bool,
}

/// Registration settings.
#[derive(Clone, Debug)]
pub struct Options {
    pub stages: Vec<Stage>,
    /// Most correspondence/solve rounds per stage.
    pub iterations: usize,
    /// A stage ends when the mean vertex motion of a round falls below this (m).
    pub settle_m: f64,
    /// Data correspondences farther than this are dropped (m).
    pub max_distance_m: f64,
    /// Data correspondences whose normals differ by more than this are dropped (rad).
    pub max_normal_angle: f64,
    /// Weight γ of the translation column in the smoothness term.
    pub gamma: f64,
    /// Pose the template's skeleton to the markers before the non-rigid stages.
    pub articulated: bool,
    /// The rest shape of that articulated start: the template, or a MakeHuman macro
    /// phenotype fitted with the pose (see [`crate::articulated`]).
    pub start_shape: crate::articulated::StartShape,
    /// Data targets on the scan's tangent planes (point-to-plane) instead of the
    /// closest points themselves.
    pub tangent_targets: bool,
    /// Scan points averaged into each data target (denoising).
    pub target_neighbours: usize,
    /// Exponent p of the short-edge stiffening (see `edge_weights`; 0 = uniform).
    pub short_edge_stiffening: f64,
    /// Most fold repairs (stiffen around folded triangles, rerun the last stage).
    pub fold_repairs: usize,
}

impl Default for Options {
    /// The phenotype start ([`crate::articulated::StartShape::Phenotype`]) and its
    /// schedule. The start is already within about a millimetre of the surface and of
    /// the body's proportions, so the stages are stiffer (3×) than
    /// [`Options::template_start`]'s and lean less on the markers (0.2×: their 5 mm
    /// noise would pull a good start off), and each data target averages 4 scan points.
    /// Chosen on validation scans (seed 6061).
    fn default() -> Self {
        let template = Self::template_start();
        Self {
            stages: template
                .stages
                .iter()
                .map(|s| Stage { stiffness: 3.0 * s.stiffness, marker_weight: 0.2 * s.marker_weight, data: s.data })
                .collect(),
            start_shape: crate::articulated::StartShape::Phenotype,
            target_neighbours: 4,
            ..template
        }
    }
}

impl Options {
    /// The template start ([`crate::articulated::StartShape::Template`]: the template
    /// proportioned by per-part scales) and the schedule made for it: markers first,
    /// then shape, then refinement, stiffness falling from 20 to 0.8.
    pub fn template_start() -> Self {
        let stage = |stiffness: f64, marker_weight: f64, data: bool| Stage { stiffness, marker_weight, data };
        Self {
            stages: vec![
                stage(20.0, 10.0, false),
                stage(20.0, 10.0, true),
                stage(10.0, 8.0, true),
                stage(5.0, 6.0, true),
                stage(2.5, 5.0, true),
                stage(1.2, 2.0, true),
                stage(0.8, 0.5, true),
            ],
            iterations: 6,
            settle_m: 2e-4,
            max_distance_m: 0.05,
            max_normal_angle: 60f64.to_radians(),
            gamma: 1.0,
            articulated: true,
            start_shape: crate::articulated::StartShape::Template,
            tangent_targets: true,
            target_neighbours: 1,
            short_edge_stiffening: 2.0,
            fold_repairs: 4,
        }
    }
}

/// What a registration produced.
#[derive(Clone, Debug)]
pub struct Registration {
    /// Registered template vertices `[V]` (m, the scan's frame).
    pub vertices: Vec<Vector3<f64>>,
    /// Vertices the data term did not reach in the last round (filled from the template).
    pub filled: Vec<bool>,
    /// Similarity scale of the marker alignment.
    pub scale: f64,
    /// RMS distance of the registered marker vertices to their points (m).
    pub marker_rms_m: f64,
    /// RMS distance of data-weighted vertices to their closest scan points (m).
    pub data_rms_m: f64,
    /// Rounds run (correspondences + solve).
    pub rounds: usize,
    /// Triangles turned over (more than 90°) from the posed start that fold repair
    /// could not undo (0 when it succeeded).
    pub folded_triangles: usize,
    /// The MakeHuman phenotype the articulated start fitted (None for other starts).
    pub phenotype: Option<bodyshape_body::Phenotype>,
}

/// Why a registration failed.
#[derive(Debug, thiserror::Error)]
pub enum RegisterError {
    #[error("marker {0} names vertex {1}, but the template has {2} vertices")]
    MarkerVertex(usize, u32, usize),
    #[error("the markers do not determine an alignment (too few, or all on a line)")]
    Alignment,
    #[error("sparse Cholesky failed: {0}")]
    Solve(String),
}

/// Similarity `x ↦ s R x + t` best mapping `from` onto `to` in least squares (Umeyama 1991).
pub fn similarity(from: &[Vector3<f64>], to: &[Vector3<f64>]) -> Option<(f64, Matrix3<f64>, Vector3<f64>)> {
    let n = from.len();
    if n < 3 || to.len() != n {
        return None;
    }
    let (ca, cb) = (from.iter().sum::<Vector3<f64>>() / n as f64, to.iter().sum::<Vector3<f64>>() / n as f64);
    let var_a = from.iter().map(|a| (a - ca).norm_squared()).sum::<f64>() / n as f64;
    let cov = from.iter().zip(to).map(|(a, b)| (b - cb) * (a - ca).transpose()).sum::<Matrix3<f64>>() / n as f64;
    let svd = cov.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * vt;
    let s = (svd.singular_values[0] + svd.singular_values[1] + d[(2, 2)] * svd.singular_values[2]) / var_a.max(1e-300);
    if !(s.is_finite() && s > 0.0) || svd.singular_values[1] < 1e-9 * svd.singular_values[0].max(1e-300) {
        return None;
    }
    Some((s, r, cb - s * r * ca))
}

/// The template's undirected edges `(i, j)`, `i < j`, sorted.
fn edges(vertex_count: usize, triangles: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut nb: Vec<Vec<u32>> = vec![Vec::new(); vertex_count];
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k].min(t[(k + 1) % 3]), t[k].max(t[(k + 1) % 3]));
            nb[a as usize].push(b);
        }
    }
    for l in &mut nb {
        l.sort_unstable();
        l.dedup();
    }
    nb
}

/// Smoothness weight of each edge `[V][neighbours > i]`: `(ℓ_median / ℓ)^p`, clamped to
/// [1, 25]. With p > 0 fine detail (short edges: eyelids, lips, fingers) is stiffer, so
/// the scan's coarser sampling and noise cannot fold it.
fn edge_weights(v: &[Vector3<f64>], upper: &[Vec<u32>], p: f64) -> Vec<Vec<f64>> {
    let mut lengths: Vec<f64> =
        upper.iter().enumerate().flat_map(|(i, nb)| nb.iter().map(move |&j| (v[i] - v[j as usize]).norm())).collect();
    lengths.sort_by(f64::total_cmp);
    let median = lengths.get(lengths.len() / 2).copied().unwrap_or(1.0).max(1e-9);
    upper
        .iter()
        .enumerate()
        .map(|(i, nb)| {
            nb.iter().map(|&j| (median / (v[i] - v[j as usize]).norm().max(1e-9)).powf(p).clamp(1.0, 25.0)).collect()
        })
        .collect()
}

/// The normal equations' lower-triangle pattern (4V × 4V): column `4i + a` holds
/// rows `4i + a ..= 4i + 3` of vertex i's own block, then `4j + a` for each
/// neighbour j > i (the smoothness term couples equal components only, G diagonal).
struct Pattern {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
}

impl Pattern {
    fn new(upper_neighbours: &[Vec<u32>]) -> Self {
        let n = upper_neighbours.len() * 4;
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0);
        for (i, nb) in upper_neighbours.iter().enumerate() {
            for a in 0..4 {
                row_idx.extend((a..4).map(|b| 4 * i + b));
                row_idx.extend(nb.iter().map(|&j| 4 * j as usize + a));
                col_ptr.push(row_idx.len());
            }
        }
        Self { n, col_ptr, row_idx }
    }
}

/// Per-round inputs of the normal equations.
struct Terms<'a> {
    /// Homogeneous template points `[V]` (centred, m).
    homogeneous: &'a [[f64; 4]],
    /// Data weight and target per vertex (centred, m).
    data: &'a [(f64, Vector3<f64>)],
    markers: &'a [Marker],
    /// Marker points, centred (m).
    marker_points: &'a [Vector3<f64>],
    stiffness: f64,
    marker_weight: f64,
    gamma: f64,
}

/// Tiny pull toward the identity transform, so a vertex set the markers and data leave
/// free cannot make N singular.
const IDENTITY_RIDGE: f64 = 1e-8;

/// Values of N (in the pattern's order) and the right-hand sides B (4V × 3).
fn assemble(
    pattern: &Pattern,
    upper_neighbours: &[Vec<u32>],
    edge_weights: &[Vec<f64>],
    degree: &[f64],
    t: &Terms,
) -> (Vec<f64>, Mat<f64>) {
    let vcount = upper_neighbours.len();
    let a2 = t.stiffness * t.stiffness;
    let g2 = [1.0, 1.0, 1.0, t.gamma * t.gamma];
    let b2 = t.marker_weight * t.marker_weight;
    // Marker contributions per vertex: Σ β² ṽṽᵀ is β² × count × ṽṽᵀ; the rhs sums points.
    let mut marker_count = vec![0.0f64; vcount];
    let mut marker_sum = vec![Vector3::zeros(); vcount];
    for (m, p) in t.markers.iter().zip(t.marker_points) {
        marker_count[m.vertex as usize] += b2;
        marker_sum[m.vertex as usize] += b2 * p;
    }
    let mut values = vec![0.0; pattern.row_idx.len()];
    let mut rhs = Mat::<f64>::zeros(pattern.n, 3);
    for i in 0..vcount {
        let h = t.homogeneous[i];
        let (w, u) = t.data[i];
        let self_weight = w + marker_count[i];
        let target = w * u + marker_sum[i];
        for a in 0..4 {
            let c = 4 * i + a;
            let start = pattern.col_ptr[c];
            for (k, b) in (a..4).enumerate() {
                let mut v = self_weight * h[a] * h[b];
                if a == b {
                    v += a2 * g2[a] * degree[i] + IDENTITY_RIDGE;
                }
                values[start + k] = v;
            }
            for (k, w) in edge_weights[i].iter().enumerate() {
                values[start + (4 - a) + k] = -a2 * g2[a] * w;
            }
            for d in 0..3 {
                let identity = if a == d { IDENTITY_RIDGE } else { 0.0 };
                rhs[(c, d)] = h[a] * target[d] + identity;
            }
        }
    }
    (values, rhs)
}

/// What every round of every stage shares.
struct StageSolver<'a> {
    triangles: &'a [[u32; 3]],
    scan: &'a Scan,
    markers: &'a [Marker],
    options: &'a Options,
    /// Centre c of the homogeneous coordinates (m).
    centre: Vector3<f64>,
    homogeneous: &'a [[f64; 4]],
    marker_points: &'a [Vector3<f64>],
    upper: &'a [Vec<u32>],
    pattern: &'a Pattern,
    symbolic_matrix: &'a SymbolicSparseColMat<usize>,
    symbolic: &'a SymbolicLlt<usize>,
}

impl StageSolver<'_> {
    /// Data weight and target of every vertex at `positions` (centred, m): the closest
    /// compatible scan point (or its tangent-plane foot), weight 0 where none is.
    fn correspondences(&self, positions: &[Vector3<f64>]) -> Vec<(f64, Vector3<f64>)> {
        let o = self.options;
        let cos_max = o.max_normal_angle.cos();
        let max_d2 = o.max_distance_m * o.max_distance_m;
        let normals = vertex_normals(positions, self.triangles);
        positions
            .par_iter()
            .zip(&normals)
            .map(|(p, n)| {
                let world = p + self.centre;
                let (j, d2) = self.scan.nearest(&world);
                let dot = n.dot(&self.scan.normals[j]);
                let facing = if self.scan.oriented { dot } else { dot.abs() };
                if d2 > max_d2 || facing < cos_max || self.scan.boundary[j] {
                    (0.0, Vector3::zeros())
                } else if o.tangent_targets {
                    // Point-to-plane in point-to-point form: the target is the foot of
                    // the vertex on the scan's local tangent plane.
                    let (u, m) = self.scan.local_plane(&world, o.target_neighbours);
                    let u = u - self.centre;
                    (1.0, p + m * m.dot(&(u - p)))
                } else {
                    (1.0, self.scan.points[j] - self.centre)
                }
            })
            .collect()
    }

    /// Runs one stage: correspondences and solves alternate until the vertices settle.
    /// Returns (rounds, vertices with data, last mean motion m).
    fn run(
        &self,
        stage: &Stage,
        edge_weights: &[Vec<f64>],
        released: &[bool],
        positions: &mut Vec<Vector3<f64>>,
        data: &mut Vec<(f64, Vector3<f64>)>,
    ) -> Result<(usize, usize, f64), RegisterError> {
        let vcount = positions.len();
        let mut degree = vec![0.0; vcount];
        for (i, (nb, w)) in self.upper.iter().zip(edge_weights).enumerate() {
            for (&j, &w) in nb.iter().zip(w) {
                degree[i] += w;
                degree[j as usize] += w;
            }
        }
        let (mut rounds, mut kept, mut last_motion) = (0, 0, f64::NAN);
        // Markers inside a released region leave too: a noisy marker on fine detail
        // (a nipple, say) folds it as readily as the data does.
        let (markers, marker_points): (Vec<Marker>, Vec<Vector3<f64>>) = self
            .markers
            .iter()
            .zip(self.marker_points)
            .filter(|(m, _)| !released[m.vertex as usize])
            .map(|(m, p)| (m.clone(), *p))
            .unzip();
        for _ in 0..self.options.iterations.max(1) {
            if stage.data {
                *data = self.correspondences(positions);
                for (d, &r) in data.iter_mut().zip(released) {
                    if r {
                        d.0 = 0.0;
                    }
                }
                kept = data.iter().filter(|d| d.0 > 0.0).count();
            }
            let terms = Terms {
                homogeneous: self.homogeneous,
                data,
                markers: &markers,
                marker_points: &marker_points,
                stiffness: stage.stiffness,
                marker_weight: stage.marker_weight,
                gamma: self.options.gamma,
            };
            let (values, mut rhs) = assemble(self.pattern, self.upper, edge_weights, &degree, &terms);
            let matrix = SparseColMat::<usize, f64>::new(self.symbolic_matrix.clone(), values);
            let llt = Llt::try_new_with_symbolic(self.symbolic.clone(), matrix.as_ref(), Side::Lower)
                .map_err(|e| RegisterError::Solve(format!("{e:?}")))?;
            llt.solve_in_place(rhs.as_mut());
            let next: Vec<Vector3<f64>> = (0..vcount)
                .map(|i| {
                    let h = self.homogeneous[i];
                    Vector3::from_fn(|d, _| (0..4).map(|a| h[a] * rhs[(4 * i + a, d)]).sum())
                })
                .collect();
            last_motion = next.iter().zip(positions.iter()).map(|(a, b)| (a - b).norm()).sum::<f64>() / vcount as f64;
            *positions = next;
            rounds += 1;
            if last_motion < self.options.settle_m {
                break;
            }
        }
        Ok((rounds, kept, last_motion))
    }
}

/// Triangles whose normal at `now` points away (more than 90°) from theirs at `before`.
pub fn folded_triangles(before: &[Vector3<f64>], now: &[Vector3<f64>], triangles: &[[u32; 3]]) -> Vec<usize> {
    let normal = |v: &[Vector3<f64>], t: &[u32; 3]| {
        let [a, b, c] = t.map(|i| v[i as usize]);
        (b - a).cross(&(c - a))
    };
    (0..triangles.len()).filter(|&t| normal(before, &triangles[t]).dot(&normal(now, &triangles[t])) < 0.0).collect()
}

/// `marked` grown by `rings` rings of edge neighbours.
fn grow(marked: &[bool], upper: &[Vec<u32>], rings: usize) -> Vec<bool> {
    let mut marked = marked.to_vec();
    for _ in 0..rings {
        let mut grown = marked.clone();
        for (i, nb) in upper.iter().enumerate() {
            for &j in nb {
                if marked[i] || marked[j as usize] {
                    grown[i] = true;
                    grown[j as usize] = true;
                }
            }
        }
        marked = grown;
    }
    marked
}

/// Registers `template` (rest vertices in the body model's topology) to `scan` guided
/// by `markers`: similarity from the markers, the skeleton posed to the markers
/// ([`crate::articulated`]), then the stages of non-rigid ICP; `progress` gets one
/// line per step.
pub fn register(
    body: &BodyModel,
    template: &Mesh,
    scan: &Scan,
    markers: &[Marker],
    options: &Options,
    progress: &mut dyn FnMut(&str),
) -> Result<Registration, RegisterError> {
    let vcount = template.vertices.len();
    for (k, m) in markers.iter().enumerate() {
        if m.vertex as usize >= vcount {
            return Err(RegisterError::MarkerVertex(k, m.vertex, vcount));
        }
    }
    // Initialisation: the similarity that best maps the marker vertices to the markers.
    let rest = template.vertices_f64();
    let from: Vec<Vector3<f64>> = markers.iter().map(|m| rest[m.vertex as usize]).collect();
    let to: Vec<Vector3<f64>> = markers.iter().map(|m| m.point).collect();
    let alignment = similarity(&from, &to).ok_or(RegisterError::Alignment)?;
    let mut phenotype = None;
    let aligned = if options.articulated && body.vertex_count() == vcount {
        let posed = crate::articulated::pose_to_scan(
            body,
            &rest,
            &template.triangles,
            markers,
            Some(scan),
            alignment,
            options.start_shape,
        );
        let (lo, hi) = posed.part_scales.iter().fold((f64::MAX, 0.0f64), |(a, b), &s| (a.min(s), b.max(s)));
        progress(&format!(
            "posed and proportioned the skeleton: scale {:.3}, parts ×{lo:.2}–{hi:.2}, markers {:.1} mm RMS{}",
            posed.scale,
            posed.marker_rms_m * 1e3,
            posed.phenotype.map(|p| format!(", phenotype {p}")).unwrap_or_default()
        ));
        phenotype = posed.phenotype;
        posed.vertices
    } else {
        let (scale, rotation, translation) = alignment;
        rest.iter().map(|v| scale * rotation * v + translation).collect()
    };
    let scale = alignment.0;
    let centre = aligned.iter().sum::<Vector3<f64>>() / vcount as f64;
    let homogeneous: Vec<[f64; 4]> =
        aligned.iter().map(|v| [v.x - centre.x, v.y - centre.y, v.z - centre.z, 1.0]).collect();
    let marker_points: Vec<Vector3<f64>> = to.iter().map(|p| p - centre).collect();

    let upper = edges(vcount, &template.triangles);
    let edge_weights = edge_weights(&aligned, &upper, options.short_edge_stiffening);
    let pattern = Pattern::new(&upper);
    let symbolic_matrix = SymbolicSparseColMat::<usize>::new_checked(
        pattern.n,
        pattern.n,
        pattern.col_ptr.clone(),
        None,
        pattern.row_idx.clone(),
    );
    let symbolic = SymbolicLlt::try_new(symbolic_matrix.as_ref(), Side::Lower)
        .map_err(|e| RegisterError::Solve(format!("{e:?}")))?;

    let solver = StageSolver {
        triangles: &template.triangles,
        scan,
        markers,
        options,
        centre,
        homogeneous: &homogeneous,
        marker_points: &marker_points,
        upper: &upper,
        pattern: &pattern,
        symbolic_matrix: &symbolic_matrix,
        symbolic: &symbolic,
    };
    let mut positions: Vec<Vector3<f64>> = aligned.iter().map(|v| v - centre).collect();
    let mut data = vec![(0.0, Vector3::zeros()); vcount];
    let mut rounds = 0;
    let mut released = vec![false; vcount];
    for (s, stage) in options.stages.iter().enumerate() {
        let (n, kept, motion) = solver.run(stage, &edge_weights, &released, &mut positions, &mut data)?;
        rounds += n;
        progress(&format!(
            "stage {}/{}: stiffness {:.2}, markers {:.2}, {} vertices on the scan, last motion {:.2} mm",
            s + 1,
            options.stages.len(),
            stage.stiffness,
            stage.marker_weight,
            kept,
            motion * 1e3
        ));
    }
    // Fold repair: a triangle turned over against the posed template is a fold the
    // scan's coarser sampling made of fine template detail (eyelids, nipples); the
    // vertices around it leave the data term, so the smoothness term keeps the
    // template's detail there, and the last stage runs again.
    let initial: Vec<Vector3<f64>> = aligned.iter().map(|v| v - centre).collect();
    if let Some(last) = options.stages.last().filter(|s| s.data) {
        for _ in 0..options.fold_repairs {
            let folded = folded_triangles(&initial, &positions, &template.triangles);
            if folded.is_empty() {
                break;
            }
            // Each repair widens the released region by two rings around what is
            // already released and the triangles still folded.
            for &t in &folded {
                for &i in &template.triangles[t] {
                    released[i as usize] = true;
                }
            }
            released = grow(&released, &upper, 2);
            let (n, _, _) = solver.run(last, &edge_weights, &released, &mut positions, &mut data)?;
            rounds += n;
            progress(&format!(
                "released {} vertices around {} folded triangles from the data and ran the last stage again",
                released.iter().filter(|r| **r).count(),
                folded.len()
            ));
        }
    }
    let vertices: Vec<Vector3<f64>> = positions.iter().map(|p| p + centre).collect();
    let marker_rms_m = (markers.iter().map(|m| (vertices[m.vertex as usize] - m.point).norm_squared()).sum::<f64>()
        / markers.len().max(1) as f64)
        .sqrt();
    let reached: Vec<f64> =
        data.iter().zip(&positions).filter(|(d, _)| d.0 > 0.0).map(|(d, p)| (d.1 - p).norm_squared()).collect();
    let data_rms_m = (reached.iter().sum::<f64>() / reached.len().max(1) as f64).sqrt();
    let filled = data.iter().map(|d| d.0 == 0.0).collect();
    let folded_triangles = folded_triangles(&initial, &positions, &template.triangles).len();
    Ok(Registration { vertices, filled, scale, marker_rms_m, data_rms_m, rounds, folded_triangles, phenotype })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn similarity_recovers_a_known_transform() {
        let from: Vec<Vector3<f64>> =
            (0..8).map(|i| Vector3::new((i % 2) as f64, ((i / 2) % 2) as f64, (i / 4) as f64 * 0.5)).collect();
        let r = Rotation3::from_euler_angles(0.3, -0.2, 1.1).into_inner();
        let to: Vec<Vector3<f64>> = from.iter().map(|x| 1.3 * r * x + Vector3::new(0.1, 2.0, -0.5)).collect();
        let (s, rr, t) = similarity(&from, &to).expect("similarity");
        assert!((s - 1.3).abs() < 1e-9 && (rr - r).norm() < 1e-9 && (t - Vector3::new(0.1, 2.0, -0.5)).norm() < 1e-9);
        let line: Vec<Vector3<f64>> = (0..5).map(|i| Vector3::new(i as f64, 0.0, 0.0)).collect();
        assert!(similarity(&line, &line).is_none());
    }
}
