//! The benchmarks (`bodyshape bench`): medians of the core operations on one thread (faer's
//! parallelism off), warm caches. Keys as CONVENTIONS.md (`mesh_from_params`,
//! `dqs_skinning`, `render_mask_front`, `synth_sample_two_masks`, …); synthesis
//! throughput, `estimate_two_views` (regression + refinement) and the reshape timings
//! (`reshape_photo_front`: fit + edit + warp of a 600×1000 photo; `reshape_warp_front`:
//! the edited body, the displacement field and resampling, given the fit),
//! `segment_photo_front` (the person of that photo flooded from the border without a
//! plate; `segment_photo_front_jpeg` the same photo stored as JPEG, quality 90), the
//! person found by BlazePose (`pose_models_load`, `person_photo_front`,
//! `person_photo_4000x3000`, `decode_photo_4000x3000_jpeg`) and
//! `register_scan` (one synthetic scan, scan preparation excluded) run on every core.

mod people;

use anyhow::Result;
use bodyshape_body::{BodyModel, Phenotype, Pose, skinning::skin_dqs};
use std::time::Instant;

/// The dataset seed `eval` holds out by default, whose bodies `estimate_two_views` times.
const HELD_OUT_SEED: u64 = 999;

/// Median, 90th percentile and count of timings (s); nulls when there are none.
fn summary(mut t: Vec<f64>) -> serde_json::Value {
    t.sort_by(f64::total_cmp);
    if t.is_empty() {
        return serde_json::json!({ "median_s": null, "p90_s": null, "n": 0 });
    }
    let q = |p: f64| t[((t.len() - 1) as f64 * p).round() as usize];
    serde_json::json!({ "median_s": q(0.5), "p90_s": q(0.9), "n": t.len() })
}

fn time(n: usize, mut f: impl FnMut()) -> Vec<f64> {
    f();
    (0..n)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect()
}

/// What every timing reads: the repetitions, the models and the default rig's
/// sample 0 of training seed 1 with its two masks, and its front photo.
struct Bench<'a> {
    n: usize,
    scape: &'a bodyshape_scape::ScapeModel,
    config: bodyshape_synth::sample::SamplerConfig,
    front: bodyshape_synth::Camera,
    masks: Vec<(bodyshape_synth::Camera, Vec<u8>)>,
    mesh0: bodyshape_geometry::Mesh,
}

/// Runs every timing with `n` repetitions (estimates: `n` held-out bodies, 11 to
/// 51) over the models at the given paths (None: the embedded ones); the JSON
/// document `bench --json` prints (medians and 90th percentiles in seconds).
pub fn run(
    body_model: Option<&std::path::Path>,
    scape_model: Option<&std::path::Path>,
    regressor: Option<&std::path::Path>,
    n: usize,
) -> Result<serde_json::Value> {
    faer::set_global_parallelism(faer::Par::Seq);
    let mut sink = 0.0;
    let (model, scape, mut out) = model_timings(body_model, scape_model, n, &mut sink)?;
    use bodyshape_synth::sample::{self, SamplerConfig};
    let config = SamplerConfig::default();
    let front = config.rig.views[0].1.clone();
    let params0 = sample::draw(&scape, &config, 1, 0);
    let mesh0 = sample::body(&scape, &params0).mesh;
    let masks: Vec<(bodyshape_synth::Camera, Vec<u8>)> = params0
        .rig
        .views
        .iter()
        .map(|(_, c)| (c.clone(), bodyshape_synth::raster::rasterise_mask(&mesh0, c)))
        .collect();
    let bench = Bench { n, scape: &scape, config, front, masks, mesh0 };
    out.extend(bench.features_and_render(&mut sink));
    if let Ok(set) = bodyshape_estimate::models::load_regressors(regressor) {
        out.extend(bench.regression(&set, &mut sink));
        out.extend(bench.estimates(&set, &mut sink));
        out.extend(bench.segmentation(&mut sink));
        out.extend(bench.people(&mut sink));
        out.extend(bench.reshape(&set, &mut sink));
    }
    out.extend(bench.synthesis(&mut sink));
    out.insert("register_scan".into(), bench.register_scan(&mut sink)?);
    out.extend(bench.throughput());
    std::hint::black_box(sink);
    out.insert("vertices".into(), model.vertex_count().into());
    out.insert("threads".into(), 1.into());
    Ok(serde_json::Value::Object(out))
}

/// The loads of the body and SCAPE models, the phenotype's rest mesh, DQS skinning
/// and a SCAPE mesh from parameters; also the models.
fn model_timings(
    body_model: Option<&std::path::Path>,
    scape_model: Option<&std::path::Path>,
    n: usize,
    sink: &mut f64,
) -> Result<(BodyModel, bodyshape_scape::ScapeModel, serde_json::Map<String, serde_json::Value>)> {
    let body_load = time(n.min(10), || {
        let _ = bodyshape_estimate::models::load_body_model(body_model);
    });
    let model: BodyModel = bodyshape_estimate::models::load_body_model(body_model)?;
    // The body model each load consumes is cloned before the clock starts.
    let mut bodies: Vec<BodyModel> = (0..n.min(10) + 1).map(|_| model.clone()).collect();
    let scape_load = time(n.min(10), || {
        if let Some(body) = bodies.pop() {
            let _ = bodyshape_estimate::models::load_scape(scape_model, body);
        }
    });
    let scape = bodyshape_estimate::models::load_scape(scape_model, model.clone())?;
    let p = Phenotype { gender: 0.8, weight: 0.7, height: 0.6, ..Default::default() };
    let rest = model.rest_vertices(&p);
    let joints = model.joints(&rest);
    let pose = Pose::named("walk", &model.skeleton, &joints).map_err(anyhow::Error::msg)?;
    let transforms = model.skeleton.skinning_transforms(&joints, &pose.rotations(), pose.root_translation);
    let phenotype_to_mesh = time(n, || {
        let v = model.rest_vertices(&p);
        *sink += v[0].x;
    });
    let dqs = time(n, || {
        let v = skin_dqs(&rest, &model.skin, &transforms);
        *sink += v[0].x;
    });
    let body_dqs = time(n, || {
        let b = model.body(&p, &pose, bodyshape_body::Skinning::Dqs);
        *sink += b.mesh.vertices[0][0] as f64;
    });
    let beta = scape.shape.prior_mean.clone();
    let scape_mesh = time(n, || {
        let b = scape.body(&beta, &pose);
        *sink += b.mesh.vertices[0][0] as f64;
    });
    let mut out = serde_json::Map::new();
    out.insert("mesh_from_params".into(), summary(scape_mesh));
    out.insert("dqs_skinning".into(), summary(dqs));
    out.insert("phenotype_to_mesh".into(), summary(phenotype_to_mesh));
    out.insert("phenotype_pose_dqs_mesh".into(), summary(body_dqs));
    out.insert("body_model_load".into(), summary(body_load));
    out.insert("scape_model_load".into(), summary(scape_load));
    Ok((model, scape, out))
}

impl Bench<'_> {
    /// One synthetic sample `i` of training seed 1: its SCAPE mesh and the rig's
    /// `layers` (the masks' pixel count summed, for the sink).
    fn one_sample(&self, i: u64, layers: &[bodyshape_synth::render::Layer]) -> f64 {
        use bodyshape_synth::render::{Background, Lighting, render};
        let (params, body) = bodyshape_synth::sample::draw_with_body(self.scape, &self.config, 1, i);
        let mesh = body.mesh;
        params
            .rig
            .views
            .iter()
            .map(|(_, c)| render(&mesh, c, layers, &Lighting::default(), Background::Flat([0, 0, 0])).mask.len() as f64)
            .sum()
    }

    /// The front mask's rasterisation and the two masks' features.
    fn features_and_render(&self, sink: &mut f64) -> serde_json::Map<String, serde_json::Value> {
        let render_mask = time(self.n, || {
            *sink += bodyshape_synth::raster::rasterise_mask(&self.mesh0, &self.front).len() as f64;
        });
        let views: Vec<(&bodyshape_synth::Camera, &[u8])> = self.masks.iter().map(|(c, m)| (c, m.as_slice())).collect();
        let features_two_views = time(self.n, || {
            *sink += bodyshape_features::extract::mask_features(&views).map_or(0.0, |f| f.values[0] as f64);
        });
        let mut out = serde_json::Map::new();
        out.insert("render_mask_front".into(), summary(render_mask));
        out.insert("features_two_views".into(), summary(features_two_views));
        out
    }

    /// Features then each two-view regressor of the set.
    fn regression(
        &self,
        set: &bodyshape_estimate::RegressorSet,
        sink: &mut f64,
    ) -> serde_json::Map<String, serde_json::Value> {
        let views: Vec<(&bodyshape_synth::Camera, &[u8])> = self.masks.iter().map(|(c, m)| (c, m.as_slice())).collect();
        let mut out = serde_json::Map::new();
        for (_, reg) in set.entries.iter().filter(|(s, _)| s.views.len() == 2 && !s.known_height) {
            let t = time(self.n, || {
                if let Ok(f) = bodyshape_features::extract::mask_features(&views) {
                    *sink += reg.predict(&f.values[..reg.inputs().min(f.values.len())])[0];
                }
            });
            out.insert(format!("regress_two_views_{}", reg.method.name()), summary(t));
        }
        out
    }

    /// `estimate_two_views` (and with the photo terms): held-out bodies estimated as
    /// `estimate` does.
    fn estimates(
        &self,
        set: &bodyshape_estimate::RegressorSet,
        sink: &mut f64,
    ) -> serde_json::Map<String, serde_json::Value> {
        use bodyshape_synth::render::{Background, Layer, Lighting, render};
        use bodyshape_synth::sample;
        let (n, scape, config) = (self.n, self.scape, &self.config);
        // Regression + refinement on every core, as `estimate` runs them (`fit_views`),
        // of distinct held-out bodies drawn as `eval` draws them (seed 999, the default
        // rig, ±1 px outline noise and small holes): each case estimated once, after one
        // warm-up case, so the median is over bodies, poses and masks, not repetitions.
        // The same bodies again from photos (shaded RGB over a textured background, the
        // noisy masks as the silhouettes) with the edge and shading terms. Pictures are
        // made off the clock.
        let cases = n.clamp(11, 51) as u64;
        let noise = bodyshape_synth::noise::MaskNoise::default();
        let (mask_cases, photo_cases): (Vec<Vec<bodyshape_fit::View>>, Vec<Vec<bodyshape_fit::View>>) = (0..=cases)
            .map(|i| {
                let (params, body) = sample::draw_with_body(scape, config, HELD_OUT_SEED, i);
                let masks = bodyshape_estimate::dataset::sample_masks(scape, &params, HELD_OUT_SEED, Some(&noise));
                let masked: Vec<bodyshape_fit::View> = params
                    .rig
                    .views
                    .iter()
                    .zip(masks)
                    .map(|((name, camera), mask)| bodyshape_fit::View {
                        name: name.clone(),
                        camera: camera.clone(),
                        mask,
                        photo: None,
                    })
                    .collect();
                let photographed = masked
                    .iter()
                    .map(|v| {
                        let r = render(
                            &body.mesh,
                            &v.camera,
                            &[Layer::Photo],
                            &Lighting::default(),
                            Background::Texture(5),
                        );
                        let photo = r.photo.map(|p| bodyshape_fit::photo_terms::intensity_of_rgb(&p));
                        bodyshape_fit::View { photo, ..v.clone() }
                    })
                    .collect();
                (masked, photographed)
            })
            .unzip();
        // The wall time of one estimate per case (the last case a warm-up) and the
        // cases whose estimate failed; β[0] to the sink. As `estimate`: mask files are
        // checked for an outline offset, photos not.
        let per_case = |all: &[Vec<bodyshape_fit::View>], sink: &mut f64| -> serde_json::Value {
            let mut estimate = |views: &[bodyshape_fit::View]| {
                let from_photos = views.iter().any(|v| v.photo.is_some());
                let options = bodyshape_estimate::MaskOffset::Auto.refine_options(from_photos);
                let started = Instant::now();
                let fitted = bodyshape_estimate::fitting::fit_views(
                    scape,
                    set,
                    views,
                    None,
                    Some(&options),
                    bodyshape_estimate::fitting::MAX_BODY_SPAN_PX,
                )
                .ok()?;
                *sink += fitted.beta[0];
                Some(started.elapsed().as_secs_f64())
            };
            let (timed, warm_up) = all.split_at(all.len() - 1);
            warm_up.iter().for_each(|v| {
                let _ = estimate(v);
            });
            let seconds: Vec<Option<f64>> = timed.iter().map(|v| estimate(v)).collect();
            let failed = seconds.iter().filter(|s| s.is_none()).count();
            let mut v = summary(seconds.iter().copied().flatten().collect());
            v["cases_s"] = seconds.into();
            v["failed"] = failed.into();
            v["held_out_seed"] = HELD_OUT_SEED.into();
            v
        };
        let mut out = serde_json::Map::new();
        out.insert("estimate_two_views".into(), per_case(&mask_cases, sink));
        out.insert("estimate_two_views_photo_terms".into(), per_case(&photo_cases, sink));
        out
    }

    /// The front photo of sample 0 (textured background).
    fn front_photo(&self) -> Vec<u8> {
        use bodyshape_synth::render::{Background, Layer, Lighting, render};
        let photo_img = render(&self.mesh0, &self.front, &[Layer::Photo], &Lighting::default(), Background::Texture(3));
        photo_img.photo.unwrap_or_default().into_iter().flatten().collect()
    }

    /// `segment_photo_front` (and `_jpeg`): the front photo segmented without a plate.
    fn segmentation(&self, sink: &mut f64) -> serde_json::Map<String, serde_json::Value> {
        let (n, front, photo) = (self.n, &self.front, self.front_photo());
        let mut regression = serde_json::Map::new();
        // Automatic segmentation of that photo (no plate), as `estimate` does: as it
        // is, and stored as JPEG (quality 90) and decoded, as `estimate` segments a
        // JPEG file (through a 3 × 3 median as well).
        use bodyshape_segment::{Compression, segment_person};
        let person_box = bodyshape_estimate::cameras::person_box(front);
        let jpeg = bodyshape_estimate::dataset::jpeg_round_trip(&photo, front.width, front.height, 90);
        let pictures = [
            ("segment_photo_front", Some(photo.clone()), Compression::Lossless),
            ("segment_photo_front_jpeg", jpeg, Compression::Lossy),
        ];
        for (key, picture, compression) in pictures {
            let Some(picture) = picture else { continue };
            let t = time(n.min(20), || {
                if let Ok(m) = segment_person(&picture, front.width, front.height, Some(person_box), compression) {
                    *sink += m[0] as f64;
                }
            });
            regression.insert(key.into(), summary(t));
        }
        regression
    }

    /// `reshape_photo_front` (fit, edit and warp) and `reshape_warp_front` (the warp
    /// given the fit) for +10 kg.
    fn reshape(
        &self,
        set: &bodyshape_estimate::RegressorSet,
        sink: &mut f64,
    ) -> serde_json::Map<String, serde_json::Value> {
        let (n, scape, front, masks, photo) = (self.n, self.scape, &self.front, &self.masks, self.front_photo());
        let front_view = vec![bodyshape_fit::View {
            name: "front".into(),
            camera: front.clone(),
            mask: masks[0].1.clone(),
            photo: None,
        }];
        let mut regression = serde_json::Map::new();
        let change = bodyshape_reshape::Change { mass_kg: Some(10.0), ..Default::default() };
        let density = bodyshape_measure::DEFAULT_DENSITY_KG_PER_L;
        // As `reshape --mask` fits (the mask's outline offset checked for).
        let options = bodyshape_estimate::MaskOffset::Auto.refine_options(false);
        let fit_front = || {
            bodyshape_estimate::fitting::fit_views(
                scape,
                set,
                &front_view,
                None,
                Some(&options),
                bodyshape_estimate::fitting::MAX_BODY_SPAN_PX,
            )
        };
        let t = time(n.min(5), || {
            if let Ok(fitted) = fit_front()
                && let Ok(r) =
                    bodyshape_reshape::reshape_fitted(scape, &fitted, front, &photo, &masks[0].1, change, density)
            {
                *sink += r.photo[0] as f64;
            }
        });
        regression.insert("reshape_photo_front".into(), summary(t));
        if let Ok(fitted) = fit_front()
            && let Ok(edit) = bodyshape_reshape::edit_shape(scape, &fitted.beta, change, density)
        {
            let t = time(n.min(20), || {
                let edited = bodyshape_reshape::body_in_photo(
                    scape,
                    &fitted.mesh,
                    &fitted.beta,
                    &edit.beta,
                    &fitted.pose,
                    fitted.turn,
                );
                let options = bodyshape_reshape::WarpOptions::default();
                if let Ok(field) = bodyshape_reshape::displacement_field(&fitted.mesh, &edited, front, &options)
                    && let Ok(out) = field.apply(&photo, 3)
                {
                    *sink += out[0] as f64;
                }
            });
            regression.insert("reshape_warp_front".into(), summary(t));
        }
        regression
    }

    /// The mask noise, one synthetic sample with two masks.
    fn synthesis(&self, sink: &mut f64) -> serde_json::Map<String, serde_json::Value> {
        use bodyshape_synth::render::Layer;
        let mut noise_rng = bodyshape_synth::sample::sample_rng(5, 5);
        let mask_noise = time(self.n, || {
            let m = bodyshape_synth::noise::perturb_mask(
                &self.masks[0].1,
                self.front.width,
                self.front.height,
                &bodyshape_synth::noise::MaskNoise::default(),
                &mut noise_rng,
            );
            *sink += m[0] as f64;
        });
        let mut i = 0u64;
        let sample_two_masks = time(self.n, || {
            i += 1;
            *sink += self.one_sample(i, &[Layer::Mask]);
        });
        let mut out = serde_json::Map::new();
        out.insert("mask_noise_front".into(), summary(mask_noise));
        out.insert("synth_sample_two_masks".into(), summary(sample_two_masks));
        out
    }

    /// Registration of one synthetic scan (seed 9090, index 0; about 90k points) on
    /// every core, two runs.
    fn register_scan(&self, sink: &mut f64) -> Result<serde_json::Value> {
        let scape = self.scape;
        Ok({
            faer::set_global_parallelism(faer::Par::rayon(0));
            let s = bodyshape_register::synthetic::synthetic_scan(
                scape,
                9090,
                0,
                false,
                bodyshape_synth::sample::ShapeSource::Phenotype,
            );
            let scan = bodyshape_register::Scan::new(&s.cloud)?;
            let mut points = 0;
            let template = bodyshape_scape::model::scape_template(&scape.body);
            let options = bodyshape_register::Options::default();
            let times = time(2, || {
                if let Ok(r) =
                    bodyshape_register::register(&scape.body, &template, &scan, &s.markers, &options, &mut |_: &str| {})
                {
                    *sink += r.vertices[0].x;
                }
                points = scan.points.len();
            });
            faer::set_global_parallelism(faer::Par::Seq);
            let mut v = summary(times);
            v["points"] = points.into();
            v
        })
    }

    /// Synthesis throughput on every core (rayon), as `bodyshape synth` runs: the
    /// median of five runs of 200 samples, with two masks and with edges and shading.
    fn throughput(&self) -> serde_json::Map<String, serde_json::Value> {
        use bodyshape_synth::render::Layer;
        let threads = rayon::current_num_threads();
        let throughput = |layers: &[Layer], count: u64| -> f64 {
            use rayon::prelude::*;
            faer::set_global_parallelism(faer::Par::Seq);
            let mut rates: Vec<f64> = (0..5u64)
                .map(|run| {
                    let start = Instant::now();
                    let s: f64 =
                        (0..count).into_par_iter().map(|i| self.one_sample(1000 + run * count + i, layers)).sum();
                    std::hint::black_box(s);
                    count as f64 / start.elapsed().as_secs_f64()
                })
                .collect();
            rates.sort_by(f64::total_cmp);
            rates[2]
        };
        let two_masks_per_s = throughput(&[Layer::Mask], 200);
        let rich_per_s = throughput(&[Layer::Mask, Layer::Edges, Layer::Shading], 200);
        let peak_mb = std::fs::read_to_string("/proc/self/status")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("VmHWM:"))
                    .and_then(|l| l.split_whitespace().nth(1))
                    .and_then(|k| k.parse::<f64>().ok())
            })
            .map(|kb| kb / 1024.0);
        let mut out = serde_json::Map::new();
        out.insert(
            "synth_throughput".into(),
            serde_json::json!({
                "two_masks_samples_per_s": two_masks_per_s,
                "masks_edges_shading_samples_per_s": rich_per_s,
                "threads": threads,
                "peak_memory_mb": peak_mb,
            }),
        );
        out
    }
}

/// The timings for people: one line of median per timing, then the throughput.
pub fn text_report(out: &serde_json::Value) -> String {
    let mut text = String::new();
    for (k, v) in out.as_object().into_iter().flatten() {
        if let Some(m) = v.get("median_s") {
            text.push_str(&format!("{k:<26} median {:>8.3} ms\n", m.as_f64().unwrap_or(0.0) * 1e3));
        }
    }
    let t = &out["synth_throughput"];
    text.push_str(&format!(
        "synth throughput ({} threads): {:.0} samples/s with two masks, {:.0} with masks, edges and shading; peak memory {:.0} MB",
        t["threads"],
        t["two_masks_samples_per_s"].as_f64().unwrap_or(f64::NAN),
        t["masks_edges_shading_samples_per_s"].as_f64().unwrap_or(f64::NAN),
        t["peak_memory_mb"].as_f64().unwrap_or(f64::NAN)
    ));
    text.push('\n');
    text
}
