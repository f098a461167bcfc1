//! `bodyshape weight-change`: two folders written by `estimate` → the change of mass
//! (with an interval from each fit's shape uncertainty), volume and girths.

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct WeightChangeArgs {
    /// Folder written by `bodyshape estimate` (the earlier pictures).
    #[arg(long)]
    pub before: PathBuf,
    /// Folder written by `bodyshape estimate` (the later pictures).
    #[arg(long)]
    pub after: PathBuf,
    /// Density (kg per litre) for both; default: the density the two estimates used
    /// (they must agree).
    #[arg(long)]
    pub density: Option<f64>,
    /// Compare even when the two heights differ by more than 3 cm.
    #[arg(long)]
    pub force: bool,
    /// Print JSON (CONVENTIONS.md keys).
    #[arg(long)]
    pub json: bool,
    /// Also write a render (PNG, front | side) of the later body coloured by its
    /// displacement from the earlier one (both mesh_standard.obj): red grew, blue shrank.
    #[arg(long)]
    pub render: Option<PathBuf>,
}

use bodyshape_estimate::weight_change::{INTERVAL_PROBABILITY, weight_change};
use bodyshape_measure::result::EstimateSummary;

/// Reads `DIR/result.json`; errors name the file.
fn read_estimate(dir: &Path) -> Result<EstimateSummary> {
    let path = dir.join("result.json");
    let name = path.display();
    if !path.is_file() {
        bail!("cannot read {name} (is {} a folder written by `bodyshape estimate`?)", dir.display());
    }
    let text = crate::files::read_json_text(&path)?;
    bodyshape_measure::result::parse_result(&text).with_context(|| format!("{name}"))
}

pub fn run(args: WeightChangeArgs) -> Result<()> {
    let before = read_estimate(&args.before)?;
    let after = read_estimate(&args.after)?;
    let change = weight_change(&before, &after, args.density, args.force)?;
    let mut doc = change.to_json();
    let warnings = &change.warnings;
    if let Some(path) = &args.render {
        if path.extension().and_then(|e| e.to_str()).map(|e| e.eq_ignore_ascii_case("png")) != Some(true) {
            bail!("--render {}: must end in .png", path.display());
        }
        let (b, a) = (args.before.join("mesh_standard.obj"), args.after.join("mesh_standard.obj"));
        let (mb, ma) = (crate::files::read_mesh(&b)?, crate::files::read_mesh(&a)?);
        if mb.triangles != ma.triangles {
            bail!("{} and {} are not in the same topology: no displacement to show", b.display(), a.display());
        }
        let (png, largest) = bodyshape_estimate::report::displacement_render(&mb, &ma, 0.02)?;
        bodyshape_geometry::atomic::write_atomic(path, &png)
            .with_context(|| format!("cannot write {}", path.display()))?;
        doc["displacement_render"] =
            serde_json::json!({ "path": path.display().to_string(), "largest_m": largest, "full_colour_at_m": 0.02 });
    }
    doc["warnings"] = serde_json::json!(warnings);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        let (dm, dv, density) = (change.mass_change_kg, change.volume_change_l, change.density_kg_per_l);
        match change.interval_kg {
            Some([lo, hi]) => println!(
                "mass change {dm:+.2} kg ({:.0}% interval {lo:+.2} to {hi:+.2} kg), volume {dv:+.2} L at {density} kg/L",
                INTERVAL_PROBABILITY * 100.0
            ),
            None => println!("mass change {dm:+.2} kg, volume {dv:+.2} L at {density} kg/L"),
        }
        for (n, v) in &change.girth_change_m {
            println!("  {n:<10} {:+.1} mm", v * 1e3);
        }
        for w in warnings {
            eprintln!("warning: {w}");
        }
    }
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct WeightChangeEvalArgs {
    /// Pairs: one body, then the same body with its mass changed through the semantic map.
    #[arg(long, default_value_t = 50)]
    pub n: u64,
    #[arg(long, default_value_t = 4242)]
    pub seed: u64,
    #[arg(long)]
    pub json: bool,
}

/// `bodyshape weight-change-eval`: synthetic pairs (a body; the same body with mass
/// changed by ±3–15 kg through the semantic map), each picture with its own pose
/// and camera jitter and mask noise; prints the error of the estimated change.
pub fn run_eval(args: WeightChangeEvalArgs, body_model: Option<&Path>) -> Result<()> {
    if args.n == 0 {
        bail!("--n must be at least 1");
    }
    let model = bodyshape_estimate::models::load_scape(None, bodyshape_estimate::models::load_body_model(body_model)?)?;
    let set = bodyshape_estimate::models::load_regressors(None)?;
    let doc = bodyshape_estimate::weight_change::weight_change_eval(&model, &set, args.n, args.seed)?;
    let (mae, sign, mean_change) = (
        doc["mass_change_mae_kg"].as_f64().unwrap_or(f64::NAN),
        doc["sign_correct_fraction"].as_f64().unwrap_or(f64::NAN),
        doc["mean_true_abs_change_kg"].as_f64().unwrap_or(f64::NAN),
    );
    if args.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!(
            "{} pairs: mass-change MAE {mae:.2} kg, sign right in {:.0}%, mean true |change| {mean_change:.1} kg",
            args.n,
            sign * 100.0
        );
    }
    Ok(())
}
