//! What an estimate writes: `result.json` (CONVENTIONS.md keys), the meshes, each
//! view's mask and overlay, and `report.html` — as (file name, bytes) for the caller
//! to write atomically or serve.

use crate::estimator::Estimate;
use crate::pictures::png;
use crate::report::{ReportView, renders, report_html};
use anyhow::Result;
use serde_json::json;

/// The input mask `[H·W]` in grey with the fitted silhouette's `fitted [H·W]`
/// outline in red (RGB `[H·W·3]`).
pub fn overlay(mask: &[u8], fitted: &[u8], width: u32, height: u32) -> Vec<u8> {
    let (w, h) = (width as usize, height as usize);
    let mut rgb = Vec::with_capacity(w * h * 3);
    for j in 0..h {
        for i in 0..w {
            let k = j * w + i;
            let inside = fitted[k] > 127;
            let edge = inside
                && [(i > 0, k.wrapping_sub(1)), (i + 1 < w, k + 1), (j > 0, k.wrapping_sub(w)), (j + 1 < h, k + w)]
                    .iter()
                    .any(|&(ok, n)| !ok || fitted[n] <= 127);
            if edge {
                rgb.extend([255, 0, 0]);
            } else {
                let g = if mask[k] > 127 { 170 } else { 40 };
                rgb.extend([g, g, g]);
            }
        }
    }
    rgb
}

impl Estimate {
    /// `result.json`: the measurements (CONVENTIONS.md), β, the pose, the mesh
    /// files' names, the estimated cameras (where estimated), the fit, the timing and
    /// the warnings.
    pub fn result_json(&self) -> Result<serde_json::Value> {
        let mut result = serde_json::to_value(&self.measurements)?;
        result["shape"] = json!(self.beta);
        if let Some(sd) = self.volume_sd_l {
            result["volume_sd_l"] = json!(sd);
            result["mass_sd_kg"] = json!(sd * self.density_kg_per_l);
        }
        result["volume_per_mask_pixel_l"] = json!(self.volume_per_mask_pixel_l);
        result["pose"] = json!({
            "axis_angle": self.pose.axis_angle.iter().map(|a| [a.x, a.y, a.z]).collect::<Vec<_>>(),
            "joints": self.joint_names,
        });
        result["mesh"] = "mesh.obj".into();
        if self.cameras_estimated {
            result["cameras"] = self.rig.to_json();
        }
        result["mesh_standard"] = "mesh_standard.obj".into();
        let fit = &self.fit;
        result["fit"] = json!({
            "silhouette_iou": self.views.iter().map(|v| (v.name.clone(), json!(v.iou))).collect::<serde_json::Map<_, _>>(),
            "refined": fit.refined,
            "photo_terms": fit.photo_terms,
            "regressor": fit.regressor,
            "setting": fit.setting,
            "regressed_mirrored": fit.regressed_mirrored,
            "working_scale": fit.working_scale,
        });
        if let Some((kept, seen)) = fit.outline_offset_px {
            result["fit"]["mask_offset_px"] = json!(kept);
            if let Some(seen) = seen {
                result["fit"]["mask_offset_seen_px"] = json!(seen);
            }
        }
        result["timing_s"] = json!({ "regress": fit.regress_s, "refine": fit.refine_s, "total": self.total_s });
        result["warnings"] = json!(self.warnings.iter().map(ToString::to_string).collect::<Vec<_>>());
        Ok(result)
    }

    /// Every output file as (name, bytes): `mesh.obj`, `.ply`, `.glb` (as
    /// photographed), `mesh_standard.obj` (measured), `mask_<view>.png`,
    /// `overlay_<view>.png`, `result.json` and `report.html`.
    pub fn files(&self) -> Result<Vec<(String, Vec<u8>)>> {
        let mut files: Vec<(String, Vec<u8>)> = vec![
            ("mesh.obj".into(), bodyshape_geometry::obj::to_string(&self.mesh).into_bytes()),
            ("mesh.ply".into(), bodyshape_geometry::ply::to_bytes(&self.mesh)),
            ("mesh.glb".into(), bodyshape_geometry::glb::to_bytes(&self.mesh)),
            ("mesh_standard.obj".into(), bodyshape_geometry::obj::to_string(&self.standard_mesh).into_bytes()),
        ];
        for v in &self.views {
            let (w, h) = (v.camera.width, v.camera.height);
            files.push((format!("mask_{}.png", v.name), png(&v.mask, w, h, image::ExtendedColorType::L8)?));
            let fitted = bodyshape_synth::raster::rasterise_mask(&self.mesh, &v.camera);
            files.push((
                format!("overlay_{}.png", v.name),
                png(&overlay(&v.mask, &fitted, w, h), w, h, image::ExtendedColorType::Rgb8)?,
            ));
        }
        let result = self.result_json()?;
        files.push(("result.json".into(), serde_json::to_string_pretty(&result)?.into_bytes()));
        let renders = renders(&self.standard_mesh)?;
        let find = |name: &str| files.iter().find(|(n, _)| n == name).map(|(_, b)| b.as_slice()).unwrap_or(&[]);
        let report_views: Vec<ReportView<'_>> = self
            .views
            .iter()
            .map(|v| ReportView {
                name: &v.name,
                mask_png: find(&format!("mask_{}.png", v.name)),
                overlay_png: find(&format!("overlay_{}.png", v.name)),
            })
            .collect();
        let html = report_html(&result, &report_views, &renders);
        files.push(("report.html".into(), html.into_bytes()));
        Ok(files)
    }

    /// One line: height, volume, mass, chest, waist, hip and each view's IoU.
    pub fn summary(&self) -> String {
        let m = &self.measurements;
        let girth = |v: Option<f64>| v.map_or("–".into(), |v| format!("{v:.3} m"));
        format!(
            "height {:.3} m, volume {:.1} L, mass {:.1} kg (density {}), chest {}, waist {}, hip {}; IoU {}",
            m.height_m,
            m.volume_l,
            m.mass_kg,
            self.density_kg_per_l,
            girth(m.chest_circ_m),
            girth(m.waist_circ_m),
            girth(m.hip_circ_m),
            self.views.iter().map(|v| format!("{} {:.3}", v.name, v.iou)).collect::<Vec<_>>().join(", ")
        )
    }
}
