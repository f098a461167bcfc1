//! Volume and girth of analytic meshes against their closed forms (within 0.5%).

use bodyshape_geometry::Mesh;
use bodyshape_measure::girth::Plane;
use bodyshape_measure::measurements::tape_girth;
use bodyshape_measure::volume;
use nalgebra::Vector3;
use std::f64::consts::PI;

/// UV sphere of radius `r` (m) centred at the origin.
fn sphere(r: f64, rings: usize, segments: usize) -> Mesh {
    bodyshape_geometry::primitives::uv_sphere([0.0; 3], r, rings, segments)
}

/// Closed cylinder of radius `r`, height `h` (m), axis y, base at y = 0.
fn cylinder(r: f64, h: f64, segments: usize, stacks: usize) -> Mesh {
    let mut v = vec![[0.0, 0.0, 0.0], [0.0, h as f32, 0.0]];
    for s in 0..=stacks {
        let y = h * s as f64 / stacks as f64;
        for j in 0..segments {
            let phi = 2.0 * PI * j as f64 / segments as f64;
            v.push([(r * phi.cos()) as f32, y as f32, (r * phi.sin()) as f32]);
        }
    }
    let at = |s: usize, j: usize| (2 + s * segments + j % segments) as u32;
    let mut t = Vec::new();
    for j in 0..segments {
        t.push([0, at(0, j), at(0, j + 1)]);
        t.push([1, at(stacks, j + 1), at(stacks, j)]);
        for s in 0..stacks {
            t.push([at(s, j), at(s + 1, j), at(s, j + 1)]);
            t.push([at(s, j + 1), at(s + 1, j), at(s + 1, j + 1)]);
        }
    }
    Mesh::new(v, t).expect("cylinder")
}

/// Axis-aligned box `[0, a] × [0, b] × [0, c]` (m), each face an `n × n` grid.
fn boxy(a: f64, b: f64, c: f64, n: usize) -> Mesh {
    let mut v: Vec<[f32; 3]> = Vec::new();
    let mut t: Vec<[u32; 3]> = Vec::new();
    let mut index = std::collections::HashMap::new();
    let mut vid = |p: [i64; 3], v: &mut Vec<[f32; 3]>| -> u32 {
        *index.entry(p).or_insert_with(|| {
            v.push([
                (a * p[0] as f64 / n as f64) as f32,
                (b * p[1] as f64 / n as f64) as f32,
                (c * p[2] as f64 / n as f64) as f32,
            ]);
            (v.len() - 1) as u32
        })
    };
    let n_i = n as i64;
    // Each face: fixed axis k at 0 or n, grid over the other two, oriented outwards.
    for k in 0..3 {
        for side in [0, n_i] {
            let (u, w) = ((k + 1) % 3, (k + 2) % 3);
            for i in 0..n_i {
                for j in 0..n_i {
                    let corner = |di: i64, dj: i64| {
                        let mut p = [0i64; 3];
                        p[k] = side;
                        p[u] = i + di;
                        p[w] = j + dj;
                        p
                    };
                    let q = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)].map(|p| vid(p, &mut v));
                    if side == n_i {
                        t.push([q[0], q[1], q[2]]);
                        t.push([q[0], q[2], q[3]]);
                    } else {
                        t.push([q[0], q[2], q[1]]);
                        t.push([q[0], q[3], q[2]]);
                    }
                }
            }
        }
    }
    Mesh::new(v, t).expect("box")
}

fn within(value: f64, truth: f64, rel: f64) -> bool {
    ((value - truth) / truth).abs() < rel
}

#[test]
fn sphere_volume_and_equator_girth() {
    let r = 0.15;
    let m = sphere(r, 48, 96);
    assert!(m.triangles.len() >= 2000);
    let v = volume(&m).expect("closed");
    assert!(within(v, 4.0 / 3.0 * PI * r.powi(3), 0.005), "volume {v}");
    let g = tape_girth(&m, &Plane::horizontal(0.0), |_| true, None).expect("section");
    assert!(within(g, 2.0 * PI * r, 0.005), "girth {g}");
}

#[test]
fn cylinder_volume_and_girth() {
    let (r, h) = (0.12, 0.8);
    let m = cylinder(r, h, 128, 10);
    assert!(m.triangles.len() >= 2000);
    let v = volume(&m).expect("closed");
    assert!(within(v, PI * r * r * h, 0.005), "volume {v}");
    let g = tape_girth(&m, &Plane::horizontal(0.37), |_| true, None).expect("section");
    assert!(within(g, 2.0 * PI * r, 0.005), "girth {g}");
    // A tilted plane cuts an ellipse: its perimeter, not the circle's.
    let tilt = 0.4f64;
    let plane = Plane::new(Vector3::new(0.0, 0.4, 0.0), Vector3::new(tilt.sin(), tilt.cos(), 0.0));
    let g = tape_girth(&m, &plane, |_| true, None).expect("section");
    let (a, b) = (r / tilt.cos(), r);
    let ramanujan = PI * (3.0 * (a + b) - ((3.0 * a + b) * (a + 3.0 * b)).sqrt());
    assert!(within(g, ramanujan, 0.005), "ellipse girth {g} vs {ramanujan}");
}

#[test]
fn box_volume_and_girth() {
    let (a, b, c) = (0.3, 0.5, 0.2);
    let m = boxy(a, b, c, 20);
    assert!(m.triangles.len() >= 2000);
    let v = volume(&m).expect("closed");
    assert!(within(v, a * b * c, 0.005), "volume {v}");
    let g = tape_girth(&m, &Plane::horizontal(0.2501), |_| true, None).expect("section");
    assert!(within(g, 2.0 * (a + c), 0.005), "girth {g}");
}

#[test]
fn open_and_inside_out_meshes_have_no_volume() {
    let mut m = sphere(0.1, 12, 24);
    let flipped =
        Mesh { vertices: m.vertices.clone(), triangles: m.triangles.iter().map(|t| [t[0], t[2], t[1]]).collect() };
    assert!(volume(&flipped).is_err());
    m.triangles.pop();
    assert!(volume(&m).is_err());
}
