//! `report.html`: one self-contained page (images inline as data URIs, no network)
//! with the inputs, the fitted outlines, renders of the fitted body from the front,
//! the side and three-quarter, and the measurement table with units and the
//! definitions of `docs/measurements.md`.

use anyhow::Result;
use bodyshape_geometry::Mesh;
use bodyshape_synth::Camera;
use bodyshape_synth::render::{Background, Layer, Lighting, render};
use nalgebra::{Matrix3, Rotation3, Vector3};

/// The measurement definitions table of docs/measurements.md, compiled in.
const DEFINITIONS: &str = include_str!("../../../docs/measurements.md");

/// (measure, definition) of a measurement key, from [`DEFINITIONS`].
fn definition(key: &str) -> Option<(String, String)> {
    let tag = format!("| `{key}` |");
    let line = DEFINITIONS.lines().find(|l| l.starts_with(&tag))?;
    let cells: Vec<&str> = line.trim_matches('|').split(" | ").map(str::trim).collect();
    Some((cells.get(1)?.to_string(), cells.get(2)?.replace('`', "")))
}

/// Standard base64 (RFC 4648) of `bytes`.
pub fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [chunk[0], *chunk.get(1).unwrap_or(&0), *chunk.get(2).unwrap_or(&0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for (i, shift) in [18, 12, 6, 0].into_iter().enumerate() {
            if i <= chunk.len() {
                out.push(ALPHABET[((n >> shift) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn img(png: &[u8], alt: &str) -> String {
    format!("<img alt=\"{}\" src=\"data:image/png;base64,{}\">", escape(alt), base64(png))
}

/// A 300 × 500 camera 4 m from the vertical axis at `azimuth_deg` (0 = in front of
/// the body, +90 = on its left), 1 m high, level.
pub fn orbit_camera(azimuth_deg: f64) -> Camera {
    let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), azimuth_deg.to_radians()).into_inner();
    let front = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    Camera {
        width: 300,
        height: 500,
        fx: 850.0,
        fy: 850.0,
        cx: 150.0,
        cy: 250.0,
        position: turn * Vector3::new(0.0, 1.0, 4.0),
        rotation: front * turn.transpose(),
    }
}

/// Shaded renders (PNG, grey on white) of a standing body from the front, the side
/// and three-quarter.
pub fn renders(mesh: &Mesh) -> Result<Vec<(String, Vec<u8>)>> {
    let mut out = Vec::new();
    for (label, azimuth) in [("front", 0.0), ("side (left)", 90.0), ("three-quarter", 45.0)] {
        let camera = orbit_camera(azimuth);
        let lighting =
            Lighting { direction: (camera.position + Vector3::new(1.0, 3.0, 0.0)).normalize(), ..Lighting::default() };
        let images = render(mesh, &camera, &[Layer::Shading], &lighting, Background::Flat([255, 255, 255]));
        let shading = images.shading.unwrap_or_default();
        let grey: Vec<u8> =
            images.mask.iter().zip(&shading).map(|(&m, &s)| if m > 127 { s.max(20) } else { 255 }).collect();
        let png = crate::pictures::png(&grey, camera.width, camera.height, image::ExtendedColorType::L8)?;
        out.push((label.to_string(), png));
    }
    Ok(out)
}

/// Renders (RGB PNG, front | side) of `after` coloured by the signed displacement
/// along its normals from `before` (same topology, both standing in the measurement
/// pose): red where the body grew, blue where it shrank, white below 1 mm, full
/// colour at ±`scale_m`; Lambert-shaded. Returns the PNG and the largest |displacement| (m).
pub fn displacement_render(before: &Mesh, after: &Mesh, scale_m: f64) -> Result<(Vec<u8>, f64)> {
    use bodyshape_synth::raster::{NO_TRIANGLE, rasterise};
    let normals = after.vertex_normals();
    let (a, b) = (after.vertices_f64(), before.vertices_f64());
    let d: Vec<f64> = a.iter().zip(&b).zip(&normals).map(|((p, q), n)| (p - q).dot(n)).collect();
    let largest = d.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let colour = |x: f64| -> [f64; 3] {
        let t = (x / scale_m).clamp(-1.0, 1.0);
        if x.abs() < 1e-3 {
            [1.0, 1.0, 1.0]
        } else if t > 0.0 {
            [1.0, 1.0 - 0.8 * t, 1.0 - 0.8 * t]
        } else {
            [1.0 + 0.8 * t, 1.0 + 0.8 * t, 1.0]
        }
    };
    let cameras = [orbit_camera(0.0), orbit_camera(90.0)];
    let (w, h) = (cameras[0].width as usize, cameras[0].height as usize);
    let mut rgb = vec![255u8; 2 * w * h * 3];
    for (k, camera) in cameras.iter().enumerate() {
        let frame = rasterise(after, camera);
        let light = (camera.position + Vector3::new(1.0, 3.0, 0.0)).normalize();
        for (p, &t) in frame.triangle.iter().enumerate() {
            if t == NO_TRIANGLE {
                continue;
            }
            let tri = after.triangles[t as usize];
            let x = tri.iter().map(|&v| d[v as usize]).sum::<f64>() / 3.0;
            let n = (normals[tri[0] as usize] + normals[tri[1] as usize] + normals[tri[2] as usize]).normalize();
            let shade = 0.35 + 0.65 * n.dot(&light).max(0.0);
            let (i, j) = (p % w, p / w);
            let at = (j * 2 * w + k * w + i) * 3;
            for (c, v) in colour(x).iter().enumerate() {
                rgb[at + c] = (v * shade * 255.0).round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    let png = crate::pictures::png(&rgb, 2 * w as u32, h as u32, image::ExtendedColorType::Rgb8)?;
    Ok((png, largest))
}

/// One input view of the report: its name and the PNGs of the mask used and the
/// fitted outline over it.
#[derive(Debug)]
pub struct ReportView<'a> {
    pub name: &'a str,
    pub mask_png: &'a [u8],
    pub overlay_png: &'a [u8],
}

/// The page: `result` is result.json's object (measurements, fit, warnings).
pub fn report_html(result: &serde_json::Value, views: &[ReportView<'_>], renders: &[(String, Vec<u8>)]) -> String {
    let num = |k: &str| result[k].as_f64();
    let mut h = String::new();
    h.push_str(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>bodyshape estimate</title><style>",
    );
    h.push_str("body{font-family:sans-serif;margin:2em;color:#222;max-width:1200px}h1{font-size:1.6em}h2{font-size:1.2em;margin-top:1.5em}");
    h.push_str(
        ".row{display:flex;flex-wrap:wrap;gap:1em}.row figure{margin:0}.row img{height:360px;border:1px solid #ccc}",
    );
    h.push_str(
        "figcaption{text-align:center;font-size:.9em;color:#555}table{border-collapse:collapse;margin-top:.5em}",
    );
    h.push_str("td,th{border:1px solid #ccc;padding:.3em .6em;text-align:left;vertical-align:top}td.v{text-align:right;white-space:nowrap}.warn{color:#a40}");
    h.push_str("</style></head><body>\n<h1>bodyshape estimate</h1>\n");
    h.push_str(&format!(
        "<p>Height <b>{:.3} m</b>, volume <b>{:.1} L</b>, mass <b>{:.1} kg</b> at density {} kg/L{}.</p>\n",
        num("height_m").unwrap_or(f64::NAN),
        num("volume_l").unwrap_or(f64::NAN),
        num("mass_kg").unwrap_or(f64::NAN),
        num("density_kg_per_l").unwrap_or(f64::NAN),
        num("mass_sd_kg").map_or(String::new(), |sd| format!(" (± {sd:.1} kg, one standard deviation of the fit)")),
    ));
    h.push_str("<h2>Inputs and fitted outlines</h2>\n<div class=\"row\">");
    for v in views {
        let iou = result["fit"]["silhouette_iou"][v.name].as_f64().map_or(String::new(), |x| format!(", IoU {x:.3}"));
        h.push_str(&format!(
            "<figure>{}<figcaption>{} mask used</figcaption></figure>",
            img(v.mask_png, "mask"),
            escape(v.name)
        ));
        h.push_str(&format!(
            "<figure>{}<figcaption>{}: fitted outline (red){}</figcaption></figure>",
            img(v.overlay_png, "overlay"),
            escape(v.name),
            iou
        ));
    }
    h.push_str("</div>\n<h2>The fitted body in the measurement pose</h2>\n<div class=\"row\">");
    for (label, png) in renders {
        h.push_str(&format!("<figure>{}<figcaption>{}</figcaption></figure>", img(png, label), escape(label)));
    }
    h.push_str("</div>\n<h2>Measurements</h2>\n<table><tr><th>measure</th><th>value</th><th>definition</th></tr>\n");
    if let Some(obj) = result.as_object() {
        for (key, value) in obj {
            let (Some(x), Some((measure, def))) = (value.as_f64(), definition(key)) else { continue };
            let shown = if key == "density_kg_per_l" {
                format!("{x:.3} kg/L")
            } else if key.ends_with("_m") {
                format!("{:.1} cm", x * 100.0)
            } else if key.ends_with("_l") {
                format!("{x:.2} L")
            } else if key.ends_with("_kg") {
                format!("{x:.2} kg")
            } else {
                format!("{x}")
            };
            h.push_str(&format!(
                "<tr><td>{}<br><code>{}</code></td><td class=\"v\">{}</td><td>{}</td></tr>\n",
                escape(&measure),
                escape(key),
                shown,
                escape(&def)
            ));
        }
    }
    h.push_str("</table>\n<p>Measurements are taken on the fitted body in the standard measurement pose (A-pose), not the photo's pose; girths are tape girths (convex hull of the plane section).</p>\n");
    if let Some(w) = result["warnings"].as_array().filter(|w| !w.is_empty()) {
        h.push_str("<h2>Warnings</h2><ul>");
        for x in w {
            h.push_str(&format!("<li class=\"warn\">{}</li>", escape(x.as_str().unwrap_or(""))));
        }
        h.push_str("</ul>\n");
    }
    h.push_str(&format!(
        "<p style=\"color:#777;font-size:.85em\">fit: {} regressor ({}), refined: {}</p>\n</body></html>\n",
        escape(result["fit"]["regressor"].as_str().unwrap_or("")),
        escape(result["fit"]["setting"].as_str().unwrap_or("")),
        result["fit"]["refined"]
    ));
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc_4648_vectors() {
        for (input, want) in [("", ""), ("f", "Zg=="), ("fo", "Zm8="), ("foo", "Zm9v"), ("foobar", "Zm9vYmFy")] {
            assert_eq!(base64(input.as_bytes()), want);
        }
    }

    #[test]
    fn displacement_render_is_red_where_the_body_grew() {
        use bodyshape_geometry::primitives::uv_sphere;
        let before = uv_sphere([0.0, 1.0, 0.0], 0.4, 24, 48);
        let after = uv_sphere([0.0, 1.0, 0.0], 0.41, 24, 48);
        let (png, largest) = displacement_render(&before, &after, 0.02).expect("render");
        assert!((largest - 0.01).abs() < 1e-3, "{largest}");
        let img = image::load_from_memory(&png).expect("png").to_rgb8();
        let centre = img.get_pixel(150, 250);
        assert!(centre[0] > centre[2] + 40, "grown surface should be red: {centre:?}");
        let (shrunk, _) = displacement_render(&after, &before, 0.02).expect("render");
        let c = image::load_from_memory(&shrunk).expect("png").to_rgb8().get_pixel(150, 250).to_owned();
        assert!(c[2] > c[0] + 40, "shrunk surface should be blue: {c:?}");
    }

    #[test]
    fn every_measurement_key_has_a_definition() {
        for key in ["height_m", "volume_l", "mass_kg", "chest_circ_m", "waist_circ_m", "hip_circ_m", "inseam_m"] {
            assert!(definition(key).is_some_and(|(m, d)| !m.is_empty() && !d.is_empty()), "{key}");
        }
    }
}
