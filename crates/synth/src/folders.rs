//! A rendered dataset on disk (`bodyshape synth`): one folder per sample, written
//! into a temporary sibling and renamed into place (its PNG layers, background
//! plates, `truth.json` and `cameras.json`), `manifest.jsonl`, and a contact sheet.

use crate::Rig;
use crate::render::{Background, Images, Layer, render};
use crate::sample::{self, SampleParams, SamplerConfig};
use anyhow::{Context, Result};
use bodyshape_geometry::atomic::write_atomic;
use bodyshape_measure::{DEFAULT_DENSITY_KG_PER_L, measure_body};
use bodyshape_scape::ScapeModel;
use std::path::{Path, PathBuf};

/// Where and how a dataset's sample folders are written.
#[derive(Clone, Debug)]
pub struct SampleFolder {
    /// The dataset's folder.
    pub out: PathBuf,
    /// The dataset's seed (backgrounds and lighting are drawn from it).
    pub seed: u64,
    /// Light each sample by a random light and skin tone.
    pub random_lighting: bool,
    /// Also write the posed mesh (`mesh.obj`).
    pub mesh: bool,
}

/// Removes sample folders a killed run left half written (`.NNNNNN.<pid>.tmp`).
pub fn remove_stale_temporaries(out: &Path) {
    let Ok(entries) = std::fs::read_dir(out) else { return };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') && name.ends_with(".tmp") && e.path().is_dir() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

pub fn sample_dir(out: &Path, index: u64) -> PathBuf {
    out.join(format!("{index:06}"))
}

pub fn write_png(path: &Path, data: &[u8], w: u32, h: u32, color: image::ExtendedColorType) -> Result<()> {
    image::save_buffer_with_format(path, data, w, h, color, image::ImageFormat::Png)
        .with_context(|| format!("writing {}", path.display()))
}

pub fn write_images(dir: &Path, view: &str, img: &Images) -> Result<()> {
    let (w, h) = (img.width, img.height);
    write_png(&dir.join(format!("mask_{view}.png")), &img.mask, w, h, image::ExtendedColorType::L8)?;
    if let Some(d) = &img.depth {
        // 16-bit millimetres, 0 outside the body.
        let mm: Vec<u8> = d
            .iter()
            .flat_map(|&z| {
                (if z.is_finite() { (z * 1000.0).round().clamp(0.0, 65535.0) as u16 } else { 0 }).to_be_bytes()
            })
            .collect();
        write_png(&dir.join(format!("depth_{view}.png")), &mm, w, h, image::ExtendedColorType::L16)?;
    }
    if let Some(n) = &img.normals {
        let rgb: Vec<u8> =
            n.iter().flat_map(|v| v.map(|c| ((c + 1.0) * 127.5).round().clamp(0.0, 255.0) as u8)).collect();
        write_png(&dir.join(format!("normals_{view}.png")), &rgb, w, h, image::ExtendedColorType::Rgb8)?;
    }
    if let Some(s) = &img.shading {
        write_png(&dir.join(format!("shading_{view}.png")), s, w, h, image::ExtendedColorType::L8)?;
    }
    if let Some(p) = &img.photo {
        write_png(&dir.join(format!("photo_{view}.png")), &p.concat(), w, h, image::ExtendedColorType::Rgb8)?;
    }
    if let Some(e) = &img.edges {
        write_png(&dir.join(format!("edges_{view}.png")), e, w, h, image::ExtendedColorType::L8)?;
    }
    Ok(())
}

/// Renders and writes one sample into a temporary folder, then renames it into place.
pub fn write_sample(
    args: &SampleFolder,
    model: &ScapeModel,
    params: &SampleParams,
    body: &bodyshape_body::Body,
    layers: &[Layer],
    background: &str,
) -> Result<()> {
    let final_dir = sample_dir(&args.out, params.index);
    let tmp = args.out.join(format!(".{:06}.{}.tmp", params.index, std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let _pending = bodyshape_geometry::atomic::pending_remove(&tmp);
    std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let result = (|| -> Result<()> {
        let bg = match background {
            "flat" => Background::Flat([128, 128, 128]),
            "gradient" => Background::Gradient([200, 210, 220], [90, 80, 70]),
            _ => Background::Texture(args.seed.wrapping_mul(31).wrapping_add(params.index)),
        };
        for (name, cam) in &params.rig.views {
            let lighting = sample::lighting(
                &SamplerConfig { random_lighting: args.random_lighting, ..SamplerConfig::default() },
                args.seed,
                params.index,
            );
            let img = render(&body.mesh, cam, layers, &lighting, bg);
            write_images(&tmp, name, &img)?;
            if layers.contains(&Layer::Photo) {
                // The background plate: the same camera with nobody in front of it.
                let plate = crate::render::background_image(bg, cam.width as usize, cam.height as usize);
                write_png(
                    &tmp.join(format!("plate_{name}.png")),
                    &plate.concat(),
                    cam.width,
                    cam.height,
                    image::ExtendedColorType::Rgb8,
                )?;
            }
        }
        let standard = sample::standard_body(model, params);
        let measurements = measure_body(&standard.mesh, &model.body, DEFAULT_DENSITY_KG_PER_L)?;
        if args.mesh {
            write_atomic(&tmp.join("mesh.obj"), bodyshape_geometry::obj::to_string(&body.mesh).as_bytes())?;
        }
        let pose: serde_json::Map<String, serde_json::Value> = model
            .body
            .skeleton
            .names
            .iter()
            .zip(&params.pose.axis_angle)
            .map(|(n, a)| (n.clone(), serde_json::json!([a.x, a.y, a.z])))
            .collect();
        let t = params.pose.root_translation;
        let truth = serde_json::json!({
            "index": params.index,
            "seed": args.seed,
            "shape": params.beta,
            "phenotype": params.phenotype.map(|p| p.to_string()),
            "pose": { "axis_angle": pose, "root_translation": [t.x, t.y, t.z] },
            "cameras": params.rig.to_json(),
            "measurements": measurements,
            "mesh": args.mesh.then_some("mesh.obj"),
        });
        write_atomic(&tmp.join("truth.json"), serde_json::to_string_pretty(&truth)?.as_bytes())?;
        // The sample's cameras on their own, as `estimate --cameras` and `reshape` read them.
        write_atomic(&tmp.join("cameras.json"), serde_json::to_string_pretty(&params.rig.to_json())?.as_bytes())?;
        let _ = std::fs::remove_dir_all(&final_dir);
        std::fs::rename(&tmp, &final_dir).with_context(|| format!("moving {} into place", final_dir.display()))?;
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    result
}

/// `manifest.jsonl`: one line per complete sample folder below `n`, by index.
pub fn write_manifest(out: &Path, n: u64) -> Result<()> {
    let mut lines = String::new();
    for i in 0..n {
        let dir = sample_dir(out, i);
        if dir.join("truth.json").exists() {
            lines.push_str(&serde_json::json!({ "index": i, "dir": format!("{i:06}") }).to_string());
            lines.push('\n');
        }
    }
    write_atomic(&out.join("manifest.jsonl"), lines.as_bytes())
        .with_context(|| format!("writing {}/manifest.jsonl", out.display()))
}

/// A grid of the first (up to 4) samples: one row each, one tile per view and layer
/// (mask, edges, shading, photo, whichever were rendered), at ¼ size.
pub fn contact_sheet(out: &Path, indices: &[u64], rig: &Rig, layers: &[Layer], path: &Path) -> Result<()> {
    let shown: Vec<Layer> =
        [Layer::Mask, Layer::Edges, Layer::Shading, Layer::Photo].into_iter().filter(|l| layers.contains(l)).collect();
    let rows: Vec<u64> = indices.iter().copied().take(4).collect();
    let (tw, th) =
        rig.views.iter().map(|(_, c)| (c.width / 4, c.height / 4)).fold((1, 1), |a, b| (a.0.max(b.0), a.1.max(b.1)));
    let cols = (shown.len() * rig.views.len()) as u32;
    let mut sheet = image::RgbImage::from_pixel(cols * tw, rows.len() as u32 * th, image::Rgb([255, 255, 255]));
    for (r, &i) in rows.iter().enumerate() {
        let mut c = 0u32;
        for (view, _) in &rig.views {
            for layer in &shown {
                let file = sample_dir(out, i).join(format!("{}_{view}.png", layer.name()));
                let tile = image::open(&file).with_context(|| format!("reading {}", file.display()))?.to_rgb8();
                let small = image::imageops::thumbnail(&tile, tw, th);
                image::imageops::overlay(&mut sheet, &small, (c * tw) as i64, (r as u32 * th) as i64);
                c += 1;
            }
        }
    }
    let mut bytes = Vec::new();
    sheet
        .write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
        .context("encoding the contact sheet")?;
    write_atomic(path, &bytes).with_context(|| format!("writing {}", path.display()))
}
