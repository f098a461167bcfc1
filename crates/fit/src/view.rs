//! The pictures a fit reads: each calibrated view's mask (and photo), and the terms
//! made from them once — signed distance fields, outlines, edges and intensities.

use crate::image_terms::{OutlinePoint, SignedDistance, outline_points};
use crate::photo_terms::{PhotoFields, photo_fields};
use bodyshape_features::contour::MaskError;
use bodyshape_synth::Camera;
use rayon::prelude::*;

/// Why refinement could not run.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("view {view}: {source}")]
    Mask { view: String, source: MaskError },
    #[error("no views given")]
    NoViews,
    #[error("the prior covariance is not positive definite")]
    Prior,
    #[error("no starting points given")]
    NoStarts,
}

/// One picture: its name, calibrated camera and mask (> 127 is body), and, when it
/// is a photo, its intensity (0–255, the mask's size) for the edge and shading terms.
#[derive(Clone, Debug)]
pub struct View {
    pub name: String,
    pub camera: Camera,
    pub mask: Vec<u8>,
    pub photo: Option<Vec<u8>>,
}

impl View {
    /// The view at 1/`k` of its resolution (`k` ≥ 1; size ⌈W/k⌉ × ⌈H/k⌉ px): the
    /// camera's focal lengths and principal point divided by `k`, so that its pixel
    /// (i, j) covers the `k` × `k` block of pixels from (k·i, k·j) and the centres
    /// keep the convention of CONVENTIONS.md (the block's centre is the pixel's).
    /// The mask by majority over each block (pixels past the image's edge count as
    /// background), a block exactly half body by a checkerboard of (i + j), so that
    /// an outline along the blocks' middle moves neither out nor in on average; the
    /// photo by each block's mean intensity.
    pub fn downscaled(&self, k: u32) -> View {
        let k = k.max(1);
        let c = &self.camera;
        let (w, h) = (c.width.div_ceil(k), c.height.div_ceil(k));
        let s = f64::from(k);
        let camera =
            Camera { width: w, height: h, fx: c.fx / s, fy: c.fy / s, cx: c.cx / s, cy: c.cy / s, ..c.clone() };
        let (full_w, full_h, k) = (c.width as usize, c.height as usize, k as usize);
        // Sum of `value` over the block of pixel (i, j) at the new resolution, and
        // how many of its pixels lie inside the image.
        let block_sum = |image: &[u8], i: usize, j: usize, value: &dyn Fn(u8) -> u32| -> (u32, u32) {
            let (mut sum, mut n) = (0, 0);
            for y in (j * k)..((j + 1) * k).min(full_h) {
                for x in (i * k)..((i + 1) * k).min(full_w) {
                    sum += image.get(y * full_w + x).map_or(0, |&p| value(p));
                    n += 1;
                }
            }
            (sum, n)
        };
        let blocks = (0..(w * h) as usize).map(|p| (p % w as usize, p / w as usize));
        let half = k * k;
        let mask = blocks
            .clone()
            .map(|(i, j)| {
                let body = 2 * block_sum(&self.mask, i, j, &|m| u32::from(m > 127)).0 as usize;
                if body > half || (body == half && (i + j) % 2 == 0) { 255 } else { 0 }
            })
            .collect();
        let photo = self.photo.as_ref().map(|gray| {
            blocks
                .map(|(i, j)| {
                    let (sum, n) = block_sum(gray, i, j, &u32::from);
                    (sum as f64 / f64::from(n.max(1))).round() as u8
                })
                .collect()
        });
        View { name: self.name.clone(), camera, mask, photo }
    }
}

/// What the image side of a view contributes, computed once.
#[derive(Debug)]
pub(crate) struct ViewTerms {
    pub(crate) field: SignedDistance,
    pub(crate) outline: Vec<OutlinePoint>,
    pub(crate) photo: Option<PhotoFields>,
}

/// The pictures as the energy reads them: each view's signed distance field and
/// outline, computed once per fit.
#[derive(Debug)]
pub struct Images {
    pub views: Vec<View>,
    pub(crate) terms: Vec<ViewTerms>,
}

impl Images {
    /// The views at half the resolution ([`View::downscaled`] by 2), no photos.
    pub fn halved(&self) -> Result<Self, FitError> {
        Self::new(self.views.iter().map(|v| View { photo: None, ..v.downscaled(2) }).collect())
    }

    /// Fields and outlines of `views` (clear errors for an empty or mis-sized mask).
    pub fn new(views: Vec<View>) -> Result<Self, FitError> {
        if views.is_empty() {
            return Err(FitError::NoViews);
        }
        let terms = views
            .par_iter()
            .map(|v| {
                let (w, h) = (v.camera.width, v.camera.height);
                let field = SignedDistance::of_mask(&v.mask, w, h)
                    .map_err(|source| FitError::Mask { view: v.name.clone(), source })?;
                let outline = outline_points(&v.mask, w, h, &field, 2)
                    .map_err(|source| FitError::Mask { view: v.name.clone(), source })?;
                let photo = v
                    .photo
                    .as_ref()
                    .map(|gray| photo_fields(gray, w, h))
                    .transpose()
                    .map_err(|source| FitError::Mask { view: v.name.clone(), source })?;
                Ok(ViewTerms { field, outline, photo })
            })
            .collect::<Result<Vec<_>, FitError>>()?;
        Ok(Self { views, terms })
    }
}
