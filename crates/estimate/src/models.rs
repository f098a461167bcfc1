//! The models a fit reads — the body model, the SCAPE model over it and the
//! regressor set — from files or the defaults embedded at build time
//! (`assets/`, committed; see `assets/ATTRIBUTION.md`).

use crate::regressors::{RegressorSet, read_set};
use anyhow::{Context, Result, bail};
use bodyshape_body::BodyModel;
use bodyshape_scape::ScapeModel;
use std::path::Path;

#[cfg(embedded_body_model)]
const EMBEDDED_BODY: Option<&[u8]> = Some(include_bytes!("../../../assets/makehuman-body.bsb.gz"));
#[cfg(not(embedded_body_model))]
const EMBEDDED_BODY: Option<&[u8]> = None;

#[cfg(embedded_scape_model)]
const EMBEDDED_SCAPE: Option<&[u8]> = Some(include_bytes!("../../../assets/scape.bsm.gz"));
#[cfg(not(embedded_scape_model))]
const EMBEDDED_SCAPE: Option<&[u8]> = None;

#[cfg(embedded_regressor)]
const EMBEDDED_REGRESSOR: Option<&[u8]> = Some(include_bytes!("../../../assets/regressor.bsr.gz"));
#[cfg(not(embedded_regressor))]
const EMBEDDED_REGRESSOR: Option<&[u8]> = None;

/// The body model from `path`, or the one embedded at build time.
pub fn load_body_model(path: Option<&Path>) -> Result<BodyModel> {
    match path {
        Some(p) => BodyModel::load(p).with_context(|| format!("body model {}", p.display())),
        None => match EMBEDDED_BODY {
            Some(bytes) => BodyModel::from_bytes(bytes).context("embedded body model"),
            None => bail!(
                "this binary was built without assets/{}; run `bodyshape assets build --wheel anny-0.6.2-py3-none-any.whl` and rebuild, or pass --body-model FILE",
                bodyshape_body::DEFAULT_MODEL_FILE
            ),
        },
    }
}

/// The SCAPE model over `body` from `path`, or the embedded default.
pub fn load_scape(path: Option<&Path>, body: BodyModel) -> Result<ScapeModel> {
    match path {
        Some(p) => ScapeModel::load(p, body).with_context(|| format!("SCAPE model {}", p.display())),
        None => match EMBEDDED_SCAPE {
            Some(b) => ScapeModel::from_bytes(b, body).context("embedded SCAPE model"),
            None => bail!(
                "this binary was built without assets/scape.bsm.gz; run `bodyshape model build` and rebuild, or pass --model FILE"
            ),
        },
    }
}

/// The regressor set from `path` or the embedded default.
pub fn load_regressors(path: Option<&Path>) -> Result<RegressorSet> {
    let bytes = match path {
        Some(p) => std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?,
        None => EMBEDDED_REGRESSOR
            .context("this binary was built without assets/regressor.bsr.gz; run `bodyshape train` and rebuild, or pass --model FILE")?
            .to_vec(),
    };
    let name = path.map_or("embedded regressor".to_string(), |p| p.display().to_string());
    let raw = bodyshape_geometry::binio::gunzip(&bytes)
        .with_context(|| format!("{name} is not a regressor file (not gzip data)"))?;
    read_set(&raw).with_context(|| name.clone())
}

/// Everything an estimate reads: the SCAPE model (over its body model) and the
/// regressor set that gives the refinement its starts.
#[derive(Debug)]
pub struct Models {
    pub scape: ScapeModel,
    pub regressors: RegressorSet,
}

impl Models {
    /// The models embedded at build time (`assets/`).
    pub fn embedded() -> Result<Self> {
        Self::load(None, None, None)
    }

    /// The body model, SCAPE model and regressor set from files, each `None` the
    /// embedded default; errors name the file.
    pub fn load(body_model: Option<&Path>, scape: Option<&Path>, regressors: Option<&Path>) -> Result<Self> {
        let scape = load_scape(scape, load_body_model(body_model)?)?;
        Ok(Self { scape, regressors: load_regressors(regressors)? })
    }
}
