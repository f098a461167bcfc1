//! The phases of one refinement as data, as SMPLify-X keeps its stages: which
//! pictures each phase fits and with which settings, built from the options alone,
//! printable ([`explain`]) and tested.

use crate::options::RefineOptions;
use crate::view::{FitError, Images};
use std::fmt;

/// What a phase does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PhaseKind {
    /// The horizontal placement and the turn alone (β, the joints and the height
    /// held), so a start placed far off is brought over the pictures first.
    Placement,
    /// The silhouettes on a coarser level of the image pyramid (`scale` of the full
    /// resolution).
    Coarse { scale: f64 },
    /// The silhouettes at full resolution before the photo terms join (photos only).
    Silhouettes,
    /// Every term at full resolution: with photos the edges and shading too.
    Full,
    /// Outlines matched by the way they face, from the converged answer; kept only
    /// where the energy with every outline matched falls too.
    Facing,
}

/// One phase: what it does, the pictures it fits and its settings.
#[derive(Clone, Debug)]
pub struct Phase<'i> {
    pub kind: PhaseKind,
    pub images: &'i Images,
    pub options: RefineOptions,
}

/// A refinement's phases in order, and the full-resolution phase's settings (the
/// proposals and the offset check start from them).
#[derive(Clone, Debug)]
pub struct Schedule<'i> {
    pub phases: Vec<Phase<'i>>,
    pub last: RefineOptions,
}

impl Schedule<'_> {
    /// Where the phase of `kind` stands, if the schedule has one.
    pub fn position(&self, kind: PhaseKind) -> Option<usize> {
        self.phases.iter().position(|p| p.kind == kind)
    }
}

/// Whether the photo terms act: some view has a photo and a photo term is weighted.
pub fn uses_photo(images: &Images, options: &RefineOptions) -> bool {
    images.views.iter().any(|v| v.photo.is_some()) && (options.edge_weight > 0.0 || options.shading_weight > 0.0)
}

/// The coarser levels of the image pyramid for `levels` (1: none), each half the
/// resolution of the one before, with its scale.
pub fn pyramid(images: &Images, levels: usize) -> Result<Vec<(Images, f64)>, FitError> {
    let mut out: Vec<(Images, f64)> = Vec::new();
    for level in 1..levels.max(1) {
        let coarser = out.last().map_or(images, |l| &l.0).halved()?;
        out.push((coarser, 0.5f64.powi(level as i32)));
    }
    Ok(out)
}

/// The phases for `options` over `images` and its `pyramid` ([`pyramid`]): the
/// placement (where `placement_truncate_px` > 0), the silhouettes coarse to fine
/// (σ, correlation and truncation scaled with each level, no outline offset), with
/// photos the silhouettes then every term (`photo_patience`,
/// `photo_relinearise_rad`), else every term, and the facing phase
/// (`facing_phase`, unless every phase matches by facing already).
pub fn phases<'i>(images: &'i Images, pyramid: &'i [(Images, f64)], options: &RefineOptions) -> Schedule<'i> {
    let photo = uses_photo(images, options);
    let silhouettes = RefineOptions { edge_weight: 0.0, shading_weight: 0.0, ..options.clone() };
    let mut phases = Vec::new();
    if options.placement_truncate_px > 0.0 {
        let placement = RefineOptions {
            refine_pose: false,
            refine_shape: false,
            hold_height: true,
            truncate_px: options.placement_truncate_px,
            patience: 0,
            outline_offset_sigma_px: None,
            ..silhouettes.clone()
        };
        phases.push(Phase { kind: PhaseKind::Placement, images, options: placement });
    }
    phases.extend(pyramid.iter().rev().map(|(level, scale)| {
        // A pixel is `1/scale` full pixels: the same outline noise is `scale` px,
        // and neighbouring residuals are that much less correlated.
        let coarse = RefineOptions {
            sigma_px: options.sigma_px * scale,
            correlation: (options.correlation * scale).max(1.0),
            truncate_px: options.truncate_px * scale,
            outline_offset_sigma_px: None,
            ..silhouettes.clone()
        };
        Phase { kind: PhaseKind::Coarse { scale: *scale }, images: level, options: coarse }
    }));
    if photo {
        phases.push(Phase { kind: PhaseKind::Silhouettes, images, options: silhouettes });
    }
    // The photo phase starts from the silhouettes' answer: shorter patience and rarer
    // rebuilds.
    let last = if photo {
        RefineOptions {
            patience: options.photo_patience,
            relinearise_rad: options.photo_relinearise_rad,
            ..options.clone()
        }
    } else {
        options.clone()
    };
    phases.push(Phase { kind: PhaseKind::Full, images, options: last.clone() });
    if options.facing_phase && !options.match_facing {
        let facing = RefineOptions { match_facing: true, ..settling(&last, options) };
        phases.push(Phase { kind: PhaseKind::Facing, images, options: facing });
    }
    Schedule { phases, last }
}

/// The last phase's settings as a start that has converged once goes on with them:
/// every outline matched, `photo_patience` and `photo_relinearise_rad`.
pub fn settling(last: &RefineOptions, options: &RefineOptions) -> RefineOptions {
    RefineOptions {
        match_facing: false,
        patience: options.photo_patience,
        relinearise_rad: options.photo_relinearise_rad,
        ..last.clone()
    }
}

impl fmt::Display for Phase<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let o = &self.options;
        let what = match self.kind {
            PhaseKind::Placement => "placement (translation and turn)".to_string(),
            PhaseKind::Coarse { scale } => format!("silhouettes at {scale} of full resolution"),
            PhaseKind::Silhouettes => "silhouettes".to_string(),
            PhaseKind::Full if o.edge_weight > 0.0 || o.shading_weight > 0.0 => "every term".to_string(),
            PhaseKind::Full => "silhouettes".to_string(),
            PhaseKind::Facing => "outlines matched by facing".to_string(),
        };
        let offset = o.outline_offset_sigma_px.map_or(String::new(), |s| format!(", outline offset σ {s} px"));
        write!(
            f,
            "{what}: σ {} px, truncation {} px, patience {}, rebuild past {:.2}°, β {}, pose {}{offset}",
            o.sigma_px,
            o.truncate_px,
            o.patience,
            o.relinearise_rad.to_degrees(),
            if o.refine_shape { "free" } else { "held" },
            if o.refine_pose { "free" } else { "held" },
        )
    }
}

/// The schedule, one numbered line a phase.
pub fn explain(schedule: &Schedule<'_>) -> String {
    schedule.phases.iter().enumerate().map(|(k, p)| format!("{}. {p}\n", k + 1)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::view::View;

    /// Images of one 40 × 60 view with a rectangle for a body, with or without a photo.
    fn images(photo: bool) -> Images {
        let camera =
            bodyshape_synth::Camera { width: 40, height: 60, ..bodyshape_synth::Rig::default_rig().views[0].1.clone() };
        let mask: Vec<u8> = (0..40 * 60)
            .map(|k| if (10..30).contains(&(k % 40)) && (10..50).contains(&(k / 40)) { 255 } else { 0 })
            .collect();
        let photo = photo.then(|| mask.iter().map(|&m| m / 2 + 40).collect());
        Images::new(vec![View { name: "front".into(), camera, mask, photo }]).expect("images")
    }

    fn kinds(s: &Schedule<'_>) -> Vec<PhaseKind> {
        s.phases.iter().map(|p| p.kind).collect()
    }

    #[test]
    fn masks_are_placed_then_fitted_then_matched_by_facing() {
        let (img, options) = (images(false), RefineOptions::default());
        let s = phases(&img, &[], &options);
        assert_eq!(kinds(&s), [PhaseKind::Placement, PhaseKind::Full, PhaseKind::Facing]);
        let placement = &s.phases[0].options;
        assert!(!placement.refine_pose && !placement.refine_shape && placement.hold_height);
        assert_eq!(placement.truncate_px, options.placement_truncate_px);
        assert!(s.phases[2].options.match_facing && !s.phases[1].options.match_facing);
        assert_eq!(s.phases[2].options.patience, options.photo_patience);
        let text = explain(&s);
        assert_eq!(text.lines().count(), 3, "{text}");
        assert!(text.starts_with("1. placement"), "{text}");
    }

    #[test]
    fn photos_fit_their_silhouettes_before_the_photo_terms() {
        let img = images(true);
        let s = phases(&img, &[], &RefineOptions::default());
        assert_eq!(kinds(&s), [PhaseKind::Placement, PhaseKind::Silhouettes, PhaseKind::Full, PhaseKind::Facing]);
        let silhouettes = &s.phases[1].options;
        assert_eq!((silhouettes.edge_weight, silhouettes.shading_weight), (0.0, 0.0));
        assert_eq!(s.last.patience, RefineOptions::default().photo_patience);
        assert_eq!(s.position(PhaseKind::Silhouettes), Some(1));
        // Without photo weights the photos are fitted as masks.
        let masks_only = RefineOptions { edge_weight: 0.0, shading_weight: 0.0, ..RefineOptions::default() };
        assert_eq!(phases(&img, &[], &masks_only).position(PhaseKind::Silhouettes), None);
    }

    #[test]
    fn a_pyramid_runs_coarse_to_fine_with_scaled_noise() {
        let img = images(false);
        let options = RefineOptions {
            pyramid_levels: 3,
            placement_truncate_px: 0.0,
            facing_phase: false,
            ..RefineOptions::default()
        };
        let levels = pyramid(&img, options.pyramid_levels).expect("pyramid");
        assert_eq!(levels.iter().map(|l| l.1).collect::<Vec<_>>(), [0.5, 0.25]);
        assert_eq!(levels[1].0.views[0].camera.width, 10);
        let s = phases(&img, &levels, &options);
        assert_eq!(kinds(&s), [PhaseKind::Coarse { scale: 0.25 }, PhaseKind::Coarse { scale: 0.5 }, PhaseKind::Full]);
        let coarsest = &s.phases[0].options;
        assert_eq!((coarsest.sigma_px, coarsest.correlation, coarsest.truncate_px), (0.25, 1.0, 6.25));
        assert!(coarsest.outline_offset_sigma_px.is_none());
    }
}
