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
/// One sort of the triangles' edges, each keyed by its vertices and the way it is
/// traversed, not a hash map (a body's 80 000 edge uses in a few ms).
pub fn check_closed(mesh: &Mesh) -> Result<(), ClosedError> {
    let mut uses: Vec<u64> = mesh
        .triangles
        .iter()
        .flat_map(|t| (0..3).map(move |k| (t[k], t[(k + 1) % 3])))
        .map(|(a, b)| (u64::from(a.min(b)) << 33) | (u64::from(a.max(b)) << 1) | u64::from(a > b))
        .collect();
    uses.sort_unstable();
    let edge = |key: u64| -> Edge { ((key >> 33) as u32, ((key >> 1) & u64::from(u32::MAX)) as u32) };
    // Sorted, so the first offending edge of each kind is the smallest.
    let (mut boundary, mut non_manifold, mut same_way) = ((0, None), (0, None), (0, None));
    for run in uses.chunk_by(|a, b| a >> 1 == b >> 1) {
        let tally = match run {
            [_] => &mut boundary,
            // Both traversals the same way round: the faces disagree on the outside.
            [a, b] if a == b => &mut same_way,
            [_, _] => continue,
            _ => &mut non_manifold,
        };
        tally.0 += 1;
        tally.1 = tally.1.or(Some(edge(run[0])));
    }
    if let (count @ 1.., Some(example)) = boundary {
        return Err(ClosedError::Boundary { count, example });
    }
    if let (count @ 1.., Some(example)) = non_manifold {
        return Err(ClosedError::NonManifold { count, example });
    }
    if let (count @ 1.., Some(example)) = same_way {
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
        assert_eq!(check_closed(&m), Err(ClosedError::Orientation { count: 3, example: (1, 2) }));
        m.triangles.pop();
        assert_eq!(check_closed(&m), Err(ClosedError::Boundary { count: 3, example: (1, 2) }));
        m.triangles.extend([[1, 2, 3], [3, 2, 1], [1, 3, 2]]);
        assert_eq!(check_closed(&m), Err(ClosedError::NonManifold { count: 3, example: (1, 2) }));
        let ring = vertex_neighbours(4, &tetrahedron().triangles);
        assert_eq!(ring[0], vec![1, 2, 3]);
    }
}
