//! Plane sections of meshes and tape-measure girths.

use bodyshape_geometry::Mesh;
use nalgebra::{Vector2, Vector3};

/// A plane through `point` (m) with unit `normal`, and an in-plane basis `(u, v)`.
#[derive(Clone, Copy, Debug)]
pub struct Plane {
    pub point: Vector3<f64>,
    pub normal: Vector3<f64>,
    pub u: Vector3<f64>,
    pub v: Vector3<f64>,
}

impl Plane {
    /// A plane through `point` with normal `normal` (need not be unit).
    pub fn new(point: Vector3<f64>, normal: Vector3<f64>) -> Self {
        let n = normal.normalize();
        let helper = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::z() };
        let u = (helper - n * n.dot(&helper)).normalize();
        let v = n.cross(&u);
        Self { point, normal: n, u, v }
    }

    /// The horizontal plane `y = height` (m); in-plane axes are world x and z.
    pub fn horizontal(height: f64) -> Self {
        Self { point: Vector3::new(0.0, height, 0.0), normal: Vector3::y(), u: Vector3::x(), v: Vector3::z() }
    }

    /// Signed distance (m) of `p` to the plane.
    #[inline]
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        (p - self.point).dot(&self.normal)
    }

    /// In-plane coordinates (m) of `p`.
    #[inline]
    pub fn project(&self, p: &Vector3<f64>) -> Vector2<f64> {
        let d = p - self.point;
        Vector2::new(d.dot(&self.u), d.dot(&self.v))
    }
}

/// Points (in-plane coordinates, m) where the plane cuts the edges of the triangles
/// selected by `keep` (triangle index → bool).
pub fn section_points(mesh: &Mesh, plane: &Plane, keep: impl Fn(usize) -> bool) -> Vec<Vector2<f64>> {
    let mut out = Vec::new();
    for t in 0..mesh.triangles.len() {
        if !keep(t) {
            continue;
        }
        let c = mesh.corners(t);
        let d = [plane.distance(&c[0]), plane.distance(&c[1]), plane.distance(&c[2])];
        for k in 0..3 {
            let (a, b) = (k, (k + 1) % 3);
            if (d[a] < 0.0) != (d[b] < 0.0) {
                let s = d[a] / (d[a] - d[b]);
                out.push(plane.project(&(c[a] + (c[b] - c[a]) * s)));
            }
        }
    }
    out
}

/// Convex hull (counter-clockwise, no repeated first point) of 2D points
/// (Andrew's monotone chain).
pub fn convex_hull(points: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    let mut p: Vec<Vector2<f64>> = points.to_vec();
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup_by(|a, b| (*a - *b).norm() < 1e-12);
    if p.len() < 3 {
        return p;
    }
    let cross = |o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>| (a - o).perp(&(b - o));
    let mut hull: Vec<Vector2<f64>> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vector2<f64>>> =
            if pass == 0 { Box::new(p.iter()) } else { Box::new(p.iter().rev()) };
        for q in iter {
            while hull.len() >= start + 2 && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], q) <= 0.0 {
                hull.pop();
            }
            hull.push(*q);
        }
        hull.pop();
    }
    hull
}

/// Perimeter (m) of a closed polygon.
pub fn perimeter(polygon: &[Vector2<f64>]) -> f64 {
    if polygon.len() < 2 {
        return 0.0;
    }
    (0..polygon.len()).map(|i| (polygon[(i + 1) % polygon.len()] - polygon[i]).norm()).sum()
}

/// Area (m²) of a closed polygon (shoelace), positive for counter-clockwise.
pub fn hull_area(polygon: &[Vector2<f64>]) -> f64 {
    (0..polygon.len()).map(|i| polygon[i].perp(&polygon[(i + 1) % polygon.len()])).sum::<f64>() / 2.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_square_with_inner_points() {
        let pts: Vec<Vector2<f64>> =
            [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.5, 0.5), (0.2, 0.7), (0.5, 0.0)]
                .iter()
                .map(|&(x, y)| Vector2::new(x, y))
                .collect();
        let h = convex_hull(&pts);
        assert_eq!(h.len(), 4);
        assert!((perimeter(&h) - 4.0).abs() < 1e-12);
        assert!((hull_area(&h) - 1.0).abs() < 1e-12);
    }
}
