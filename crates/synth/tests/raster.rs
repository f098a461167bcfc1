//! The rasteriser against analytic projections, and its coverage guarantees.

use bodyshape_geometry::Mesh;
use bodyshape_synth::raster::{rasterise, rasterise_all};
use bodyshape_synth::{Camera, Rig};
use std::f64::consts::PI;

use bodyshape_geometry::primitives::{cuboid, uv_sphere as sphere};

fn cams() -> (Camera, Camera) {
    let rig = Rig::default_rig();
    (rig.views[0].1.clone(), rig.views[1].1.clone())
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b
}

#[test]
fn sphere_mask_area_matches_its_analytic_projection() {
    let (front, side) = cams();
    let r = 0.3;
    let m = sphere([0.0, 1.0, 0.0], r, 96, 192);
    for cam in [&front, &side] {
        let d: f64 = 4.0;
        // On-axis sphere: a circle of radius f r / √(d² − r²) pixels.
        let truth = PI * cam.fx * cam.fy * r * r / (d * d - r * r);
        let area = rasterise(&m, cam).area() as f64;
        assert!(rel(area, truth) < 0.005, "area {area} vs {truth}");
    }
}

#[test]
fn box_mask_area_matches_its_analytic_projection() {
    let (front, side) = cams();
    // Large enough that one pixel of quantisation per side stays below 0.5%.
    let m = cuboid([-0.7, -0.4, -0.5], [0.7, 2.4, 0.5]);
    // Each camera's axis passes through the box: the outline is the nearest face.
    let truth_front = (front.fx * 1.4 / 3.5) * (front.fy * 2.8 / 3.5);
    let truth_side = (side.fx * 1.0 / 3.3) * (side.fy * 2.8 / 3.3);
    let a = rasterise(&m, &front).area() as f64;
    let b = rasterise(&m, &side).area() as f64;
    assert!(rel(a, truth_front) < 0.005, "front {a} vs {truth_front}");
    assert!(rel(b, truth_side) < 0.005, "side {b} vs {truth_side}");
}

/// Background pixels not connected to the image border (4-connectivity).
fn enclosed_background(mask: &[u8], w: usize, h: usize) -> Vec<usize> {
    let mut seen = vec![false; w * h];
    let mut stack: Vec<usize> = (0..w)
        .flat_map(|i| [i, (h - 1) * w + i])
        .chain((0..h).flat_map(|j| [j * w, j * w + w - 1]))
        .filter(|&k| mask[k] == 0)
        .collect();
    while let Some(k) = stack.pop() {
        if seen[k] || mask[k] != 0 {
            continue;
        }
        seen[k] = true;
        let (i, j) = (k % w, k / w);
        if i > 0 {
            stack.push(k - 1)
        }
        if i + 1 < w {
            stack.push(k + 1)
        }
        if j > 0 {
            stack.push(k - w)
        }
        if j + 1 < h {
            stack.push(k + w)
        }
    }
    (0..w * h).filter(|&k| mask[k] == 0 && !seen[k]).collect()
}

#[test]
fn closed_meshes_render_without_holes_and_contain_their_vertices() {
    let (front, side) = cams();
    let body_model = bodyshape_body::BodyModel::load(&bodyshape_body::source_tree_model_path()).expect("model");
    let rest = body_model.rest_vertices(&bodyshape_body::Phenotype::default());
    let pose = bodyshape_body::Pose::named("a-pose", &body_model.skeleton, &body_model.joints(&rest)).expect("pose");
    let body = body_model.body(&bodyshape_body::Phenotype::default(), &pose, bodyshape_body::Skinning::Dqs).mesh;
    for mesh in [sphere([0.1, 1.1, -0.1], 0.25, 32, 64), cuboid([-0.2, 0.5, -0.1], [0.3, 1.5, 0.2]), body] {
        for cam in [&front, &side] {
            let frame = rasterise(&mesh, cam);
            let (w, h) = (cam.width as usize, cam.height as usize);
            let mask = frame.mask();
            // The depth-free mask path covers exactly the same pixels.
            assert_eq!(bodyshape_synth::raster::rasterise_mask(&mesh, cam), mask);
            // Enclosed background is real between a body's touching fingers, never a
            // crack: no triangle may contain the centre of an uncovered pixel.
            for k in enclosed_background(&mask, w, h) {
                let c = ((k % w) as f64 + 0.5, (k / w) as f64 + 0.5);
                for tri in &mesh.triangles {
                    let p = tri.map(|i| cam.project(&mesh.vertex(i as usize)));
                    let e =
                        |a: usize, b: usize| (p[b].u - p[a].u) * (c.1 - p[a].v) - (p[b].v - p[a].v) * (c.0 - p[a].u);
                    let (e0, e1, e2) = (e(1, 2), e(2, 0), e(0, 1));
                    let strictly_inside =
                        (e0 > 1e-9 && e1 > 1e-9 && e2 > 1e-9) || (e0 < -1e-9 && e1 < -1e-9 && e2 < -1e-9);
                    assert!(!strictly_inside, "crack at pixel {k}");
                }
            }
            if mesh.vertices.len() < 5000 {
                assert!(enclosed_background(&mask, w, h).is_empty(), "hole in a convex mesh's mask");
            }
            // Every projected vertex lies in the mask dilated by one pixel.
            let covered = |i: i64, j: i64| {
                i >= 0 && j >= 0 && (i as usize) < w && (j as usize) < h && mask[j as usize * w + i as usize] != 0
            };
            for k in 0..mesh.vertices.len() {
                let p = cam.project(&mesh.vertex(k));
                let (i, j) = (p.u.floor() as i64, p.v.floor() as i64);
                let near = (-1..=1).any(|di| (-1..=1).any(|dj| covered(i + di, j + dj)));
                assert!(near, "vertex {k} projects outside the dilated mask at ({}, {})", p.u, p.v);
            }
        }
    }
}

#[test]
fn shared_edges_are_covered_exactly_once() {
    // A square split into two triangles, edges through pixel centres: every pixel
    // centre inside the square is covered once, none twice (coverage counted per triangle).
    let cam = Camera {
        width: 64,
        height: 64,
        fx: 64.0,
        fy: 64.0,
        cx: 0.0,
        cy: 0.0,
        position: nalgebra::Vector3::new(0.0, 0.0, -1.0),
        rotation: nalgebra::Matrix3::identity(),
    };
    // Corners exactly at pixel centres: u = 64 x at z = 1, and k/128 is exact in f32.
    let x = |u: f64| u / 64.0;
    let quad = Mesh::new(
        vec![
            [x(10.5) as f32, x(10.5) as f32, 0.0],
            [x(40.5) as f32, x(10.5) as f32, 0.0],
            [x(40.5) as f32, x(50.5) as f32, 0.0],
            [x(10.5) as f32, x(50.5) as f32, 0.0],
        ],
        vec![[0, 1, 2], [0, 2, 3]],
    )
    .expect("quad");
    let both = rasterise_all(&quad, &cam).area();
    let one = rasterise_all(&Mesh::new(quad.vertices.clone(), vec![[0, 1, 2]]).expect("t"), &cam).area();
    let two = rasterise_all(&Mesh::new(quad.vertices.clone(), vec![[0, 2, 3]]).expect("t"), &cam).area();
    assert_eq!(one + two, both, "the diagonal's pixels were counted twice or dropped");
    // Top-left rule on the square: left and top edges in, right and bottom out → 30 × 40.
    assert_eq!(both, 30 * 40);
}
