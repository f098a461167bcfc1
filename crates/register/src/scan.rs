//! A raw scan ready for registration: checked points, unit normals, hole-boundary
//! flags and a kd-tree.

use bodyshape_geometry::PointCloud;
use bodyshape_geometry::topology::edge_triangles;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rayon::prelude::*;
use std::num::NonZero;

/// Fewest points a scan may have.
pub const MIN_POINTS: usize = 1000;
/// Neighbours used to estimate normals and find hole boundaries.
const NEIGHBOURS: usize = 16;
/// A point is on a hole boundary when its neighbours, seen in its tangent plane,
/// leave an empty sector wider than this (rad): inside a surface the largest gap
/// between neighbours is well under 90°.
const BOUNDARY_GAP: f64 = std::f64::consts::FRAC_PI_2 * 1.2;

/// Why a scan cannot be registered.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ScanError {
    #[error("the scan has {0} points; a body scan needs at least {MIN_POINTS}")]
    TooFewPoints(usize),
    #[error("point {0} has a non-finite coordinate (NaN or infinity)")]
    NonFinite(usize),
    #[error(
        "the scan is {extent:.0} units tall: it looks like it is in millimetres; bodyshape reads meters (divide the coordinates by 1000)"
    )]
    Millimetres { extent: f64 },
    #[error("the scan is {extent:.2} m across: too small for a body (are the units meters?)")]
    TooSmall { extent: f64 },
    #[error("the scan is degenerate: its points lie on a {0} (thinnest extent {1:.4} m)")]
    Degenerate(&'static str, f64),
}

/// A scan in meters (world frame, y up): points `[P]`, unit normals `[P]` (from the
/// file when it has them, else estimated by local PCA and then unoriented), whether
/// each point lies on a hole boundary, and a kd-tree over the points.
#[derive(Debug)]
pub struct Scan {
    pub points: Vec<Vector3<f64>>,
    pub normals: Vec<Vector3<f64>>,
    /// Whether the normals have a known outward orientation (read from the file).
    pub oriented: bool,
    pub boundary: Vec<bool>,
    tree: ImmutableKdTree<f64, 3>,
}

impl Scan {
    /// Checks and prepares a scan read from a file.
    pub fn new(cloud: &PointCloud) -> Result<Self, ScanError> {
        let points: Vec<Vector3<f64>> =
            cloud.points.iter().map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)).collect();
        if let Some(i) = points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
            return Err(ScanError::NonFinite(i));
        }
        if points.len() < MIN_POINTS {
            return Err(ScanError::TooFewPoints(points.len()));
        }
        check_size(&points)?;
        let raw: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree = ImmutableKdTree::new_from_slice(&raw);
        let neighbours: Vec<Vec<usize>> = points
            .par_iter()
            .map(|p| {
                tree.nearest_n::<SquaredEuclidean>(
                    &[p.x, p.y, p.z],
                    NonZero::<usize>::new(NEIGHBOURS).unwrap_or(NonZero::<usize>::MIN),
                )
                .into_iter()
                .map(|n| n.item as usize)
                .collect()
            })
            .collect();
        let file_normals = cloud.normals.as_ref().filter(|n| n.len() == points.len());
        let (normals, oriented): (Vec<Vector3<f64>>, bool) = match file_normals {
            Some(n) => (
                n.iter()
                    .zip(&neighbours)
                    .zip(&points)
                    .map(|((v, nb), p)| {
                        Vector3::new(v[0] as f64, v[1] as f64, v[2] as f64)
                            .try_normalize(1e-12)
                            .unwrap_or_else(|| pca_normal(p, nb, &points))
                    })
                    .collect(),
                true,
            ),
            None => (neighbours.par_iter().zip(&points).map(|(nb, p)| pca_normal(p, nb, &points)).collect(), false),
        };
        let boundary = if cloud.triangles.is_empty() {
            neighbours.par_iter().enumerate().map(|(i, nb)| on_boundary(i, nb, &points, &normals[i])).collect()
        } else {
            mesh_boundary(points.len(), &cloud.triangles)
        };
        Ok(Self { points, normals, oriented, boundary, tree })
    }

    /// Index and squared distance (m²) of the scan point nearest to `q`.
    pub fn nearest(&self, q: &Vector3<f64>) -> (usize, f64) {
        let n = self.tree.nearest_one::<SquaredEuclidean>(&[q.x, q.y, q.z]);
        (n.item as usize, n.distance)
    }

    /// Indices of the `k` scan points nearest to `q`, nearest first.
    pub fn nearest_k(&self, q: &Vector3<f64>, k: usize) -> Vec<usize> {
        let k = NonZero::<usize>::new(k).unwrap_or(NonZero::<usize>::MIN);
        self.tree.nearest_n::<SquaredEuclidean>(&[q.x, q.y, q.z], k).into_iter().map(|n| n.item as usize).collect()
    }

    /// A denoised surface sample near `q`: the mean position and mean normal (unit,
    /// signs aligned with the nearest point's) of the `k` nearest points.
    pub fn local_plane(&self, q: &Vector3<f64>, k: usize) -> (Vector3<f64>, Vector3<f64>) {
        let near = self.nearest_k(q, k);
        let first = self.normals[near[0]];
        let mut centroid = Vector3::zeros();
        let mut normal = Vector3::zeros();
        for &j in &near {
            centroid += self.points[j];
            let n = self.normals[j];
            normal += if n.dot(&first) < 0.0 { -n } else { n };
        }
        (centroid / near.len() as f64, normal.try_normalize(1e-12).unwrap_or(first))
    }

    /// Number of points on hole boundaries.
    pub fn boundary_count(&self) -> usize {
        self.boundary.iter().filter(|&&b| b).count()
    }
}

/// Refuses scans whose size says "not meters" or "not a body".
fn check_size(points: &[Vector3<f64>]) -> Result<(), ScanError> {
    let mut lo = points[0];
    let mut hi = points[0];
    for p in points {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let extent = (hi - lo).max();
    if extent > 10.0 {
        return Err(ScanError::Millimetres { extent });
    }
    if extent < 0.3 {
        return Err(ScanError::TooSmall { extent });
    }
    let centroid = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let cov =
        points.iter().map(|p| (p - centroid) * (p - centroid).transpose()).sum::<Matrix3<f64>>() / points.len() as f64;
    let mut ev: Vec<f64> = SymmetricEigen::new(cov).eigenvalues.iter().map(|e| e.max(0.0).sqrt()).collect();
    ev.sort_by(f64::total_cmp);
    if ev[1] < 0.01 {
        return Err(ScanError::Degenerate("line", ev[1]));
    }
    if ev[0] < 0.01 {
        return Err(ScanError::Degenerate("plane", ev[0]));
    }
    Ok(())
}

/// Unit normal of the plane through a point's neighbours (smallest principal axis).
fn pca_normal(p: &Vector3<f64>, neighbours: &[usize], points: &[Vector3<f64>]) -> Vector3<f64> {
    let centroid = neighbours.iter().map(|&j| points[j]).sum::<Vector3<f64>>() / neighbours.len().max(1) as f64;
    let cov =
        neighbours.iter().map(|&j| (points[j] - centroid) * (points[j] - centroid).transpose()).sum::<Matrix3<f64>>();
    let e = SymmetricEigen::new(cov);
    let k = e.eigenvalues.imin();
    let n = e.eigenvectors.column(k).into_owned();
    if n.iter().all(|c| c.is_finite()) && n.norm() > 0.5 {
        n.normalize()
    } else {
        (p - centroid).try_normalize(1e-12).unwrap_or(Vector3::y())
    }
}

/// Whether point `i`'s neighbours leave an empty sector wider than [`BOUNDARY_GAP`]
/// around it in its tangent plane.
fn on_boundary(i: usize, neighbours: &[usize], points: &[Vector3<f64>], normal: &Vector3<f64>) -> bool {
    let p = points[i];
    let u = normal.cross(&if normal.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() }).normalize();
    let v = normal.cross(&u);
    let mut angles: Vec<f64> = neighbours
        .iter()
        .filter(|&&j| j != i)
        .map(|&j| {
            let d = points[j] - p;
            d.dot(&v).atan2(d.dot(&u))
        })
        .collect();
    if angles.len() < 3 {
        return true;
    }
    angles.sort_by(f64::total_cmp);
    let wrap = angles[0] + std::f64::consts::TAU - angles[angles.len() - 1];
    let widest = angles.windows(2).map(|w| w[1] - w[0]).fold(wrap, f64::max);
    widest > BOUNDARY_GAP
}

/// Vertices of a mesh scan on a boundary edge (an edge with one triangle).
fn mesh_boundary(count: usize, triangles: &[[u32; 3]]) -> Vec<bool> {
    let mut boundary = vec![false; count];
    for (edge, tris) in edge_triangles(triangles) {
        if tris.len() == 1 {
            boundary[edge.0 as usize] = true;
            boundary[edge.1 as usize] = true;
        }
    }
    boundary
}

/// Unit vertex normals `[V]` of positions on the template's triangles (area weighted).
pub fn vertex_normals(v: &[Vector3<f64>], triangles: &[[u32; 3]]) -> Vec<Vector3<f64>> {
    bodyshape_geometry::mesh::normal_sums(v, triangles)
        .into_iter()
        .map(|x| x.try_normalize(1e-30).unwrap_or(Vector3::y()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize, spacing: f64, z: impl Fn(f64, f64) -> f64) -> Vec<[f32; 3]> {
        let mut out = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let (x, y) = (i as f64 * spacing, j as f64 * spacing);
                out.push([x as f32, y as f32, z(x, y) as f32]);
            }
        }
        out
    }

    #[test]
    fn finds_the_rim_of_a_hole_and_refuses_bad_scans() {
        // A bumpy 0.6 m patch with a hole of radius 5 cm in the middle.
        let pts: Vec<[f32; 3]> = grid(60, 0.01, |x, y| 0.06 * (x * 8.0).sin() * (y * 6.0).cos() + 0.3 * x)
            .into_iter()
            .filter(|p| ((p[0] - 0.3).powi(2) + (p[1] - 0.3).powi(2)).sqrt() > 0.05)
            .collect();
        let scan = Scan::new(&PointCloud { points: pts.clone(), ..PointCloud::default() }).expect("scan");
        let near_hole = |p: &Vector3<f64>| (((p.x - 0.3).powi(2) + (p.y - 0.3).powi(2)).sqrt() - 0.05).abs() < 0.012;
        let near_edge = |p: &Vector3<f64>| p.x < 0.012 || p.y < 0.012 || p.x > 0.578 || p.y > 0.578;
        for (p, &b) in scan.points.iter().zip(&scan.boundary) {
            if b {
                assert!(near_hole(p) || near_edge(p), "interior point {p:?} flagged");
            }
        }
        let rim = scan.points.iter().zip(&scan.boundary).filter(|(p, _)| near_hole(p)).count();
        let rim_flagged = scan.points.iter().zip(&scan.boundary).filter(|(p, b)| near_hole(p) && **b).count();
        assert!(rim_flagged * 3 > rim, "{rim_flagged} of {rim} rim points flagged");
        // Flat patch: degenerate; millimetres; too few; NaN.
        let flat = grid(40, 0.01, |_, _| 0.0);
        assert!(matches!(
            Scan::new(&PointCloud { points: flat, ..PointCloud::default() }),
            Err(ScanError::Degenerate("plane", _))
        ));
        let mm: Vec<[f32; 3]> = pts.iter().map(|p| p.map(|c| c * 1000.0)).collect();
        assert!(matches!(
            Scan::new(&PointCloud { points: mm, ..PointCloud::default() }),
            Err(ScanError::Millimetres { .. })
        ));
        assert_eq!(
            Scan::new(&PointCloud { points: pts[..10].to_vec(), ..PointCloud::default() }).err(),
            Some(ScanError::TooFewPoints(10))
        );
        let mut nan = pts.clone();
        nan[5][1] = f32::NAN;
        assert_eq!(
            Scan::new(&PointCloud { points: nan, ..PointCloud::default() }).err(),
            Some(ScanError::NonFinite(5))
        );
    }
}
