//! A body fitted to calibrated views: the regressor's starts, then the refinement,
//! at a working resolution that keeps the body within a pixel span.

use crate::regressors::{RegressorSet, pick_regressor};
use crate::starts::regression_starts;
use crate::views::readable_views;
use crate::warning::Warning;
use anyhow::Result;
use bodyshape_body::Pose;
use bodyshape_fit::{Images, RefineOptions, View, refine_best};
use bodyshape_scape::ScapeModel;

/// A body fitted to calibrated masks: regression, then (optionally) refinement.
#[derive(Debug)]
pub struct Fitted {
    pub beta: Vec<f64>,
    /// The fitted pose without the turn.
    pub pose: Pose,
    /// Turn about the vertical (rad) of the refined placement (0 without refinement).
    pub turn: f64,
    /// The fitted body in the world frame.
    pub mesh: bodyshape_geometry::Mesh,
    /// Silhouette IoU per view.
    pub iou: Vec<(String, f64)>,
    /// β's Laplace covariance `[K × K]` (empty without refinement).
    pub beta_covariance: Vec<f64>,
    /// Regressor method and setting label.
    pub regressor: String,
    pub setting: String,
    pub regress_s: f64,
    pub refine_s: f64,
    /// The outline offset taken out of the masks (px, 0 when none was) and, where it
    /// was checked for ([`RefineOptions::outline_offset_keep_from_px`]), the offset
    /// the check found; None when the masks were taken as exact.
    pub outline_offset_px: Option<(f64, Option<f64>)>,
    /// The factor the views were fitted at 1/k of their resolution by
    /// ([`working_scale`]; 1: full resolution).
    pub working_scale: u32,
    /// True when the views were regressed as their mirror image (a side camera at −x;
    /// [`crate::starts::seen_mirrored`]).
    pub mirrored: bool,
    /// What the user should know about the start (cameras far from the training rig).
    pub warnings: Vec<Warning>,
    /// The refinement's energy at the answer, less the terms centred on its start
    /// ([`bodyshape_fit::Terms::start_free`]; at the working resolution; NaN
    /// without refinement): what fits of the same pictures through other cameras are
    /// compared by.
    pub energy: f64,
}

/// Fitted silhouette IoU under which `estimate` refuses to write a result: the fit has
/// failed. Held-out fits score 0.95 and more on noisy masks (0.92 on photos); bodies in
/// poses far from a measurement pose (`synth --wide-poses`: kneeling, lunging) score
/// 0.00–0.78, with heights up to 0.9 m off (12 bodies).
pub const FAILED_FIT_IOU: f64 = 0.8;

/// How the masks' outline offset is treated (`--mask-offset`;
/// [`RefineOptions::outline_offset_sigma_px`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MaskOffset {
    /// The masks are taken as exact.
    Off,
    /// The offset is fitted with the body in every phase.
    Fit,
    /// The masks are fitted as exact, then the offset from that answer, kept where it
    /// reads 0.3 px or more; masks segmented from photos
    /// here are taken as exact (the segmentation loses fingers, which reads as an offset).
    Auto,
}

impl MaskOffset {
    /// Every treatment with its name (`off`, `fit`, `auto`).
    pub const ALL: [(&'static str, Self); 3] = [("off", Self::Off), ("fit", Self::Fit), ("auto", Self::Auto)];

    /// Its name as `--mask-offset` takes it.
    pub fn name(self) -> &'static str {
        Self::ALL.iter().find(|(_, m)| *m == self).map_or("auto", |(n, _)| n)
    }

    /// `off`, `fit` or `auto`.
    pub fn parse(text: &str) -> Result<Self, String> {
        Self::ALL
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(text))
            .map(|(_, m)| *m)
            .ok_or_else(|| format!("'{text}': expected off, fit or auto"))
    }

    /// The refinement settings for this treatment, for masks segmented from photos
    /// (`from_photos`) or given as mask files. Masks segmented from photos get no
    /// restart ([`RefineOptions::restart_points_off`]): their outlines are off by more
    /// than 3 px in places (the automatic segmentation's, not the fit's), where the
    /// restart's gate would open on most photo pairs for no gain
    /// (docs/log/refinement.md).
    pub fn refine_options(self, from_photos: bool) -> RefineOptions {
        let (sigma, keep_from) = match self {
            Self::Off => (None, None),
            Self::Fit => (Some(MASK_OFFSET_SIGMA_PX), None),
            Self::Auto if from_photos => (None, None),
            Self::Auto => (Some(MASK_OFFSET_SIGMA_PX), Some(MASK_OFFSET_KEEP_FROM_PX)),
        };
        let defaults = RefineOptions::default();
        RefineOptions {
            outline_offset_sigma_px: sigma,
            outline_offset_keep_from_px: keep_from,
            restart_points_off: if from_photos { 0 } else { defaults.restart_points_off },
            ..defaults
        }
    }
}

impl std::fmt::Display for MaskOffset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The offset (px) from which `--mask-offset auto` takes it out, as one Gauss–Newton
/// step from the exact-mask fit reads it ([`RefineOptions::outline_offset_keep_from_px`]).
/// Validation seed 5 (40 two-view cases): noisy exact masks read −0.17 to +0.09 px,
/// masks grown by a pixel +0.46 to +0.67, shrunk −0.75 to −0.41 (the full fit then
/// finds ±0.8).
pub const MASK_OFFSET_KEEP_FROM_PX: f64 = 0.3;

/// Standard deviation (px) of the prior on the masks' outline offset.
/// The outline's thousands of points decide the offset: 0.3, 0.5 and 1 px found the
/// same offsets on validation seed 5 (40 two-view cases: 0.80–0.81 px on masks grown
/// by one pixel).
pub const MASK_OFFSET_SIGMA_PX: f64 = 1.0;

/// An outline offset taken out from which `estimate` says what it means (px): with
/// `--mask-offset fit` noisy exact masks fit within ±0.1 px (validation seed 5);
/// `auto` takes out none under [`MASK_OFFSET_KEEP_FROM_PX`].
pub const NOTABLE_MASK_OFFSET_PX: f64 = 0.2;

/// What an outline offset taken out of the masks ([`Fitted::outline_offset_px`])
/// means, where it is [`NOTABLE_MASK_OFFSET_PX`] or more.
pub fn mask_offset_warning(outline_offset_px: Option<(f64, Option<f64>)>) -> Option<Warning> {
    let d = outline_offset_px.map(|o| o.0).filter(|d| d.abs() >= NOTABLE_MASK_OFFSET_PX)?;
    Some(Warning::MaskOffset { offset_px: d })
}

/// The most pixels the body spans in the pictures a fit works on, by default
/// (`estimate --max-body-px`): [`working_scale`]. The held-out accuracy was measured
/// with the body ~480 px tall (the default rig). Six bodies in 12-megapixel pictures
/// (~2000 px tall, noise-free masks; docs/log/13-commands-measured.md, "Large pictures") took a
/// median 20.5 s (up to 47 s) at full resolution and 3.6 s at a third (volume 0.08%
/// against 0.27% mean absolute error); 1080 × 1920 pictures stay at full resolution.
pub const MAX_BODY_SPAN_PX: u32 = 1000;

/// The body's span in a mask `[H·W]` (> 127 body): the longer side of its bounding
/// box (px; 0 for an empty mask).
fn body_span_px(mask: &[u8], width: u32) -> u32 {
    let w = width.max(1) as usize;
    let (mut lo, mut hi) = ((usize::MAX, usize::MAX), (0, 0));
    for (p, _) in mask.iter().enumerate().filter(|(_, m)| **m > 127) {
        let (x, y) = (p % w, p / w);
        lo = (lo.0.min(x), lo.1.min(y));
        hi = (hi.0.max(x), hi.1.max(y));
    }
    if lo.0 == usize::MAX { 0 } else { ((hi.0 - lo.0).max(hi.1 - lo.1) + 1) as u32 }
}

/// The factor k ≥ 1 by which `views` are fitted at 1/k of their resolution
/// ([`View::downscaled`]): the smallest with the body spanning at most
/// `max_body_px` in every view (0: 1, full resolution).
pub fn working_scale(views: &[View], max_body_px: u32) -> u32 {
    let span = views.iter().map(|v| body_span_px(&v.mask, v.camera.width)).max().unwrap_or(0);
    if max_body_px == 0 { 1 } else { span.div_ceil(max_body_px).max(1) }
}

/// Regresses β and the pose from the views' masks with the best regressor of `set`
/// for these views (and a known height, if given), then refines with `refine`'s
/// settings (None: regression only). Views where the body spans more than
/// `max_body_px` are fitted at reduced resolution ([`working_scale`]); the IoU and
/// the outline offset are given at the views' own.
pub fn fit_views(
    model: &ScapeModel,
    set: &RegressorSet,
    views: &[View],
    height_m: Option<f64>,
    refine: Option<&RefineOptions>,
    max_body_px: u32,
) -> Result<Fitted> {
    let working_scale = working_scale(views, max_body_px);
    if working_scale == 1 {
        return fit_views_as_given(model, set, views, height_m, refine);
    }
    let working: Vec<View> = views.iter().map(|v| v.downscaled(working_scale)).collect();
    let fitted = fit_views_as_given(model, set, &working, height_m, refine)?;
    let k = f64::from(working_scale);
    let outline_offset_px = fitted.outline_offset_px.map(|(kept, seen)| (kept * k, seen.map(|s| s * k)));
    // As the refinement gives it: the fitted silhouette's outline moved by the offset.
    let kept_px = outline_offset_px.map_or(0.0, |o| o.0);
    let iou = views
        .iter()
        .map(|v| {
            let (w, h) = (v.camera.width, v.camera.height);
            let seen = bodyshape_synth::raster::rasterise_mask(&fitted.mesh, &v.camera);
            let seen = bodyshape_fit::outline_moved(seen, w, h, kept_px);
            (v.name.clone(), bodyshape_fit::iou(&seen, &v.mask))
        })
        .collect();
    Ok(Fitted { iou, outline_offset_px, working_scale, ..fitted })
}

/// [`fit_views`] at the views' own resolution.
fn fit_views_as_given(
    model: &ScapeModel,
    set: &RegressorSet,
    views: &[View],
    height_m: Option<f64>,
    refine: Option<&RefineOptions>,
) -> Result<Fitted> {
    let (reading, notes) = readable_views(views)?;
    let (reg, setting) = pick_regressor(set, &reading, height_m)?;
    let t0 = std::time::Instant::now();
    let regressed = regression_starts(model, reg, &setting, &reading, height_m.unwrap_or(0.0))?;
    let mut warnings = notes;
    for (name, degrees) in &regressed.off_rig {
        warnings.push(Warning::OffRig { view: name.clone(), degrees: *degrees });
    }
    let (starts, mirrored) = (regressed.starts, regressed.mirrored);
    let (beta, pose) = starts[0].clone();
    let regress_s = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
    let (regressor, setting) = (reg.method.name().to_string(), setting.label());
    let Some(options) = refine else {
        let mesh = model.body(&beta, &pose).mesh;
        let iou = views
            .iter()
            .map(|v| {
                let fitted = bodyshape_synth::raster::rasterise_mask(&mesh, &v.camera);
                (v.name.clone(), bodyshape_fit::iou(&fitted, &v.mask))
            })
            .collect();
        let refine_s = t1.elapsed().as_secs_f64();
        return Ok(Fitted {
            beta,
            pose,
            turn: 0.0,
            mesh,
            iou,
            beta_covariance: Vec::new(),
            regressor,
            setting,
            regress_s,
            refine_s,
            outline_offset_px: None,
            working_scale: 1,
            mirrored,
            warnings,
            energy: f64::NAN,
        });
    };
    let images = Images::new(views.to_vec())?;
    let fit = refine_best(model, &images, &starts, options)?;
    Ok(Fitted {
        beta: fit.beta,
        pose: fit.pose,
        turn: fit.turn,
        mesh: fit.mesh,
        iou: fit.iou,
        beta_covariance: fit.beta_covariance,
        regressor,
        setting,
        regress_s,
        refine_s: t1.elapsed().as_secs_f64(),
        outline_offset_px: options.outline_offset_sigma_px.map(|_| (fit.outline_offset_px, fit.outline_offset_seen_px)),
        working_scale: 1,
        mirrored,
        warnings,
        energy: fit.terms.start_free(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_working_scale_brings_the_body_within_the_cap() {
        let mut view = crate::views::view_round("front", 0.0);
        let w = view.camera.width as usize;
        assert_eq!(working_scale(std::slice::from_ref(&view), 10), 1, "an empty mask");
        for (y, x) in (100..130).flat_map(|y| (50..60).map(move |x| (y, x))) {
            view.mask[y * w + x] = 255;
        }
        assert_eq!(body_span_px(&view.mask, view.camera.width), 30);
        let scale = |cap| working_scale(std::slice::from_ref(&view), cap);
        assert_eq!([scale(0), scale(30), scale(29), scale(15), scale(10), scale(9)], [1, 1, 2, 2, 3, 4]);
    }

    #[test]
    fn a_mask_offset_is_named_and_parsed_back() {
        for (name, m) in MaskOffset::ALL {
            assert_eq!(MaskOffset::parse(name), Ok(m));
            assert_eq!(m.to_string(), name);
        }
        assert!(MaskOffset::parse("grow").is_err());
        assert_eq!(mask_offset_warning(Some((0.1, None))), None);
        assert_eq!(mask_offset_warning(Some((-0.4, Some(-0.4)))), Some(Warning::MaskOffset { offset_px: -0.4 }));
    }
}
