//! Edge adjacency of triangle meshes and the closed-surface (watertight) check.

use crate::mesh::Mesh;
use std::collections::HashMap;

/// An undirected edge `(min, max)` of vertex indices.
pub type Edge = (u32, u32);

/// Undirected edges of `triangles` with the triangles that use them (in order of appearance).
pub fn edge_triangles(triangles: &[[u32; 3]]) -> HashMap<Edge, Vec<u32>> {
    let mut map: HashMap<Edge, Vec<u32>> = HashMap::with_capacity(triangles.len() * 3 / 2);
    for (t, tri) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            map.entry((a.min(b), a.max(b))).or_default().push(t as u32);
        }
    }
    map
}

/// Why a mesh does not bound a volume.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ClosedError {
    #[error("mesh is open: {count} edges belong to only one triangle (e.g. vertices {example:?})")]
    Boundary { count: usize, example: Edge },
    #[error("mesh is not manifold: {count} edges are shared by more than two triangles (e.g. {example:?})")]
    NonManifold { count: usize, example: Edge },
    #[error(
        "faces are not consistently oriented: {count} edges are used twice in the same direction (e.g. {example:?})"
    )]
    Orientation { count: usize, example: Edge },
}

/// Checks that every edge is shared by exactly two triangles that traverse it in
/// opposite directions: a closed, consistently oriented surface. The example edge
/// an error names is the smallest offending one (the message is deterministic).
pub fn check_closed(mesh: &Mesh) -> Result<(), ClosedError> {
    let mut directed: HashMap<(u32, u32), u32> = HashMap::with_capacity(mesh.triangles.len() * 3);
    for tri in &mesh.triangles {
        for k in 0..3 {
            *directed.entry((tri[k], tri[(k + 1) % 3])).or_insert(0) += 1;
        }
    }
    let edges = edge_triangles(&mesh.triangles);
    let mut boundary = (0, None);
    let mut non_manifold = (0, None);
    for (&edge, tris) in &edges {
        match tris.len() {
            1 => {
                boundary.0 += 1;
                boundary.1 = Some(boundary.1.map_or(edge, |e: Edge| e.min(edge)));
            }
            2 => {}
            _ => {
                non_manifold.0 += 1;
                non_manifold.1 = Some(non_manifold.1.map_or(edge, |e: Edge| e.min(edge)));
            }
        }
    }
    if let (count @ 1.., Some(example)) = boundary {
        return Err(ClosedError::Boundary { count, example });
    }
    if let (count @ 1.., Some(example)) = non_manifold {
        return Err(ClosedError::NonManifold { count, example });
    }
    let mut bad = (0, None);
    for (&(a, b), &n) in &directed {
        if n > 1 || !directed.contains_key(&(b, a)) {
            bad.0 += 1;
            let e = (a.min(b), a.max(b));
            bad.1 = Some(bad.1.map_or(e, |x: Edge| x.min(e)));
        }
    }
    if let (count @ 1.., Some(example)) = bad {
        return Err(ClosedError::Orientation { count, example });
    }
    Ok(())
}

/// Vertex neighbours (one ring) `[V]` from the triangles, sorted and deduplicated.
pub fn vertex_neighbours(vertex_count: usize, triangles: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut ring = vec![Vec::new(); vertex_count];
    for tri in triangles {
        for k in 0..3 {
            ring[tri[k] as usize].push(tri[(k + 1) % 3]);
            ring[tri[k] as usize].push(tri[(k + 2) % 3]);
        }
    }
    for r in &mut ring {
        r.sort_unstable();
        r.dedup();
    }
    ring
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetrahedron() -> Mesh {
        Mesh::new(
            vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        )
        .expect("mesh")
    }

    #[test]
    fn closed_open_and_flipped() {
        let mut m = tetrahedron();
        assert_eq!(check_closed(&m), Ok(()));
        m.triangles[3] = [1, 3, 2];
        assert!(matches!(check_closed(&m), Err(ClosedError::Orientation { .. })));
        m.triangles.pop();
        assert!(matches!(check_closed(&m), Err(ClosedError::Boundary { count: 3, .. })));
        let ring = vertex_neighbours(4, &tetrahedron().triangles);
        assert_eq!(ring[0], vec![1, 2, 3]);
    }
}
