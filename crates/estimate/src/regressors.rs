//! Regressor sets: what each regressor reads ([`Setting`]), the stature model the
//! known-height settings condition β with ([`HeightModel`]), and the file format
//! (`BSREGSET`, gzip-compressed; bounds-checked reads).

use anyhow::{Context, Result, bail};
use bodyshape_learn::{Method, Regressor};
use bodyshape_scape::ScapeModel;
use bodyshape_synth::Rig;
use bodyshape_synth::sample::{self, SampleParams};

/// The default rig's views named in the comma-separated list `v`.
pub fn parse_views(v: &str) -> Result<Rig> {
    let names: Vec<String> = v.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect();
    if names.is_empty() {
        bail!("--views names no view");
    }
    Rig::default_rig().select(&names).map_err(anyhow::Error::msg).context("--views")
}

/// The feature blocks of one view, in the order [`bodyshape_features::extract::mask_features`] writes them:
/// name and length.
pub const FEATURE_BLOCKS: [(&str, usize); 2] = [
    ("contour", 2 * bodyshape_features::descriptors::CONTOUR_POINTS),
    ("distance", bodyshape_features::descriptors::DISTANCE_GRID.0 * bodyshape_features::descriptors::DISTANCE_GRID.1),
];

/// Parses a comma-separated list of [`FEATURE_BLOCKS`] names into their indices.
pub fn parse_feature_blocks(list: &str) -> Result<Vec<usize>> {
    let mut blocks: Vec<usize> = list
        .split(',')
        .map(|b| {
            FEATURE_BLOCKS
                .iter()
                .position(|(n, _)| *n == b.trim())
                .with_context(|| format!("unknown feature block {b:?} (known: contour, distance)"))
        })
        .collect::<Result<_>>()?;
    blocks.sort_unstable();
    blocks.dedup();
    Ok(blocks)
}

/// What a regressor reads: calibrated views, which feature blocks of each, and
/// optionally the known height.
#[derive(Clone, Debug, PartialEq)]
pub struct Setting {
    pub views: Vec<String>,
    /// Indices into [`FEATURE_BLOCKS`], ascending.
    pub blocks: Vec<usize>,
    /// The person's height (m, standard pose) is a feature too (`--height-m`).
    pub known_height: bool,
}

impl Setting {
    /// `front,side`, `front,side+height`, `front#contour` (a subset of the feature
    /// blocks), as the regressor file stores it.
    pub fn label(&self) -> String {
        let mut s = self.views.join(",");
        if self.known_height {
            s.push_str("+height");
        }
        if self.blocks.len() != FEATURE_BLOCKS.len() {
            let names: Vec<&str> = self.blocks.iter().map(|&b| FEATURE_BLOCKS[b].0).collect();
            s.push('#');
            s.push_str(&names.join(","));
        }
        s
    }

    /// Parses [`Setting::label`]; views must be in the default rig.
    pub fn parse(label: &str) -> Result<Self> {
        let (rest, blocks) = match label.split_once('#') {
            Some((r, b)) => (r, parse_feature_blocks(b)?),
            None => (label, (0..FEATURE_BLOCKS.len()).collect()),
        };
        let mut parts = rest.split('+');
        let views = parse_views(parts.next().unwrap_or(""))?.views.into_iter().map(|v| v.0).collect();
        let mut known_height = false;
        for input in parts {
            match input.trim() {
                "height" => known_height = true,
                other => bail!("{label:?}: unknown input {other:?} (the known input is height)"),
            }
        }
        Ok(Self { views, blocks, known_height })
    }

    /// Features this setting reads.
    pub fn feature_count(&self) -> usize {
        self.views.len() * self.blocks.iter().map(|&b| FEATURE_BLOCKS[b].1).sum::<usize>()
            + usize::from(self.known_height)
    }

    /// The feature vector of this setting from a sample's full-rig features and
    /// (if needed) its height.
    pub fn features(&self, all_views: &[f32], rig: &Rig, height_m: f64) -> Vec<f32> {
        let per_view: usize = FEATURE_BLOCKS.iter().map(|b| b.1).sum();
        let mut f = Vec::with_capacity(self.feature_count());
        for name in &self.views {
            if let Some(k) = rig.views.iter().position(|v| &v.0 == name) {
                let view = &all_views[k * per_view..((k + 1) * per_view).min(all_views.len())];
                let mut start = 0;
                for (b, (_, len)) in FEATURE_BLOCKS.iter().enumerate() {
                    if self.blocks.contains(&b) {
                        f.extend_from_slice(&view[start..(start + len).min(view.len())]);
                    }
                    start += len;
                }
            }
        }
        if self.known_height {
            f.push(height_m as f32);
        }
        f
    }
}

/// Stature as a linear function of β, `h ≈ a·β + b` (least squares over the
/// training bodies), and the direction `g = Σ a / (aᵀ Σ a)` (Σ the PCA prior's
/// covariance) along which a known height moves β: conditioning a Gaussian with
/// covariance Σ on the linear observation `a·β = h − b`.
#[derive(Clone, Debug, PartialEq)]
pub struct HeightModel {
    pub gradient: Vec<f64>,
    pub offset: f64,
    pub direction: Vec<f64>,
}

impl HeightModel {
    /// Fits on β `[N][K]` and statures `[N]` (m), with the prior covariance `[K × K]`.
    pub fn fit(betas: &[Vec<f64>], heights: &[f64], prior_covariance: &[f64]) -> Result<Self> {
        let x: Vec<Vec<f32>> = betas.iter().map(|b| b.iter().map(|&v| v as f32).collect()).collect();
        let y: Vec<Vec<f64>> = heights.iter().map(|&h| vec![h]).collect();
        let k = betas.first().map_or(0, Vec::len);
        let ridge = Regressor::least_squares(&x, &y)?;
        // Undo the standardisations: h = mean_h + scale_h (w₀ + Σ w_j (β_j − μ_j)/s_j).
        let (map, head) = (&ridge.map, &ridge.heads[0]);
        let (th, ts) = (ridge.target_mean[0], ridge.target_scale[0]);
        let gradient: Vec<f64> = (0..k).map(|j| ts * head[1 + j] as f64 / map.scale[j]).collect();
        let offset = th + ts * head[0] as f64 - (0..k).map(|j| gradient[j] * map.mean[j]).sum::<f64>();
        let sa: Vec<f64> = (0..k).map(|r| (0..k).map(|c| prior_covariance[r * k + c] * gradient[c]).sum()).collect();
        let asa: f64 = gradient.iter().zip(&sa).map(|(a, b)| a * b).sum();
        if !(asa.is_finite() && asa > 0.0) {
            bail!("stature does not depend on β in this model");
        }
        Ok(Self { gradient, offset, direction: sa.iter().map(|v| v / asa).collect() })
    }

    /// β moved so its body's stature is `height_m`: Newton steps along the
    /// direction, each measuring the rebuilt body.
    pub fn condition(&self, model: &ScapeModel, params: &SampleParams, beta: &[f64], height_m: f64) -> Vec<f64> {
        let mut b = beta.to_vec();
        for _ in 0..2 {
            let p = SampleParams { beta: Some(b.clone()), phenotype: None, ..params.clone() };
            let dh = height_m - standard_height(model, &p);
            b.iter_mut().zip(&self.direction).for_each(|(v, g)| *v += g * dh);
        }
        b
    }
}

/// The best regressor of `entries` for `setting`: the mixture of experts, else
/// kernel ridge, else ridge (the order of the eval table).
pub fn best_regressor<'a>(entries: &'a [SetEntry], setting: &Setting) -> Option<&'a Regressor> {
    let rank = |m: Method| match m {
        Method::Ridge => 0,
        Method::Kernel => 1,
        Method::Mixture => 2,
    };
    entries.iter().filter(|(s, _)| s == setting).max_by_key(|(_, r)| rank(r.method)).map(|(_, r)| r)
}

/// Magic tag and version of a regressor set file (regressors per view setting).
pub const SET_MAGIC: &str = "BSREGSET";
/// v3: features of contours rectified to a canonical camera, root translation from
/// the first view's ground point (v2 files were learned on unrectified features).
pub const SET_VERSION: u32 = 3;

/// One regressor of a set: what it reads and the model.
pub type SetEntry = (Setting, Regressor);

/// The regressors of a file and the stature model the known-height settings use.
#[derive(Debug)]
pub struct RegressorSet {
    pub entries: Vec<SetEntry>,
    pub height: Option<HeightModel>,
}

/// Reads a regressor set.
pub fn read_set(bytes: &[u8]) -> Result<RegressorSet> {
    let mut r = bodyshape_geometry::binio::Reader::new(bytes, SET_MAGIC, SET_VERSION)?;
    let n = r.u32("entry count")? as usize;
    if n == 0 || n > 64 {
        bail!("regressor file: {n} entries (expected 1 to 64)");
    }
    let mut out = Vec::new();
    for _ in 0..n {
        let setting = Setting::parse(&r.str("setting")?)?;
        let blob = r.u32s("regressor")?;
        let bytes: Vec<u8> = blob.iter().flat_map(|w| w.to_le_bytes()).collect();
        let len = r.u32("regressor length")? as usize;
        if len > bytes.len() {
            bail!("regressor file: a regressor block is shorter than its length");
        }
        let reg = Regressor::from_bytes(&bytes[..len])?;
        let expected = setting.feature_count();
        if reg.inputs() != expected {
            bail!(
                "regressor file: a {} regressor reads {} features, its setting {} needs {expected}",
                reg.method.name(),
                reg.inputs(),
                setting.label()
            );
        }
        out.push((setting, reg));
    }
    let height = match r.u32("height model flag")? {
        0 => None,
        _ => {
            let (gradient, direction) = (r.f32s("height gradient")?, r.f32s("height direction")?);
            let offset = r.f64("height offset")?;
            if gradient.len() != direction.len() || gradient.iter().chain(&direction).any(|v| !v.is_finite()) {
                bail!("regressor file: malformed height model");
            }
            let f = |v: Vec<f32>| v.into_iter().map(f64::from).collect();
            Some(HeightModel { gradient: f(gradient), offset, direction: f(direction) })
        }
    };
    r.finish()?;
    if out.iter().any(|(s, _)| s.known_height) && height.is_none() {
        bail!("regressor file: known-height regressors without a height model");
    }
    Ok(RegressorSet { entries: out, height })
}

/// The bytes of a regressor set file (before compression) of `set` and `height`.
pub fn write_set(set: &[SetEntry], height: Option<&HeightModel>) -> Vec<u8> {
    let mut w = bodyshape_geometry::binio::Writer::new(SET_MAGIC, SET_VERSION);
    w.u32(set.len() as u32);
    for (setting, reg) in set {
        w.str(&setting.label());
        let mut bytes = reg.to_bytes();
        let len = bytes.len();
        bytes.resize(len.div_ceil(4) * 4, 0);
        let words: Vec<u32> = bytes.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        w.u32s(&words);
        w.u32(len as u32);
    }
    match height {
        None => w.u32(0),
        Some(h) => {
            w.u32(1);
            let f = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
            w.f32s(&f(&h.gradient));
            w.f32s(&f(&h.direction));
            w.f64(h.offset);
        }
    }
    w.bytes
}

/// Height (m) of a sample's body in the standard measurement pose: its top, the
/// lowest vertex standing on y = 0.
pub fn standard_height(model: &ScapeModel, params: &SampleParams) -> f64 {
    let mesh = sample::standard_body(model, params).mesh;
    let (lo, hi) = mesh
        .vertices
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v[1] as f64), hi.max(v[1] as f64)));
    hi - lo
}

/// The best regressor of `set` for these views (and a known height, if given; else
/// the same views without it), and its setting.
pub fn pick_regressor<'a>(
    set: &'a RegressorSet,
    views: &[bodyshape_fit::View],
    height_m: Option<f64>,
) -> Result<(&'a bodyshape_learn::Regressor, Setting)> {
    let names: Vec<String> = views.iter().map(|v| v.name.clone()).collect();
    let wanted = Setting { views: names.clone(), blocks: vec![0, 1], known_height: height_m.is_some() };
    let pick = |s: &Setting| best_regressor(&set.entries, s);
    let without_height = Setting { known_height: false, ..wanted.clone() };
    let reg = pick(&wanted).or_else(|| pick(&without_height)).with_context(|| {
        let mut trained: Vec<String> = Vec::new();
        for (s, _) in &set.entries {
            let views = s.views.join("+");
            if !trained.contains(&views) {
                trained.push(views);
            }
        }
        let hint = if names.iter().any(|n| n == "front") {
            ""
        } else {
            "; a front view is needed (estimate --front; reshape --view front)"
        };
        format!(
            "the regressor file has no regressor for the {} view{} (it reads {}){hint}",
            names.join("+"),
            if names.len() > 1 { "s" } else { "" },
            trained.join(", ")
        )
    })?;
    let setting = set.entries.iter().find(|(_, r)| std::ptr::eq(r, reg)).map(|(s, _)| s.clone()).unwrap_or(wanted);
    Ok((reg, setting))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_round_trip_and_select_their_features() {
        let rig = Rig::default_rig();
        for label in ["front,side", "front+height", "side#contour", "front,side+height#distance"] {
            let s = Setting::parse(label).expect("parses");
            assert_eq!(s.label(), label);
            // Full-rig features: view k's block b filled with 10k + b.
            let all: Vec<f32> = (0..2)
                .flat_map(|k| {
                    FEATURE_BLOCKS.iter().enumerate().flat_map(move |(b, (_, n))| vec![(10 * k + b) as f32; *n])
                })
                .collect();
            let f = s.features(&all, &rig, 1.75);
            assert_eq!(f.len(), s.feature_count(), "{label}");
            assert_eq!(f.last() == Some(&1.75), s.known_height, "{label}");
            let side_contour = f.contains(&10.0);
            assert_eq!(side_contour, s.views.contains(&"side".to_string()) && s.blocks.contains(&0), "{label}");
        }
        assert!(Setting::parse("front+weight").is_err());
        assert!(Setting::parse("top").is_err());
        assert!(Setting::parse("front#colour").is_err());
    }
}
