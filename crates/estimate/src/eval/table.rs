//! `eval`'s table for people (without `--json`).

/// The eval table for people: mean absolute errors, one row per method and setting,
/// each line ending in a newline.
pub fn text_table(table: &[serde_json::Value]) -> String {
    let mut out = format!(
        "{:<19} {:<17} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>6} {:>6}",
        "method (MAE)",
        "views",
        "vert mm",
        "hgt mm",
        "chst mm",
        "wst mm",
        "hip mm",
        "vol %",
        "mass kg",
        "pose °",
        "yaw °",
        "ms"
    );
    out.push('\n');
    for r in table {
        let g = |k: &str| r[k]["mean"].as_f64().unwrap_or(f64::NAN);
        let mut v: Vec<&str> =
            r["views"].as_array().map(|a| a.iter().filter_map(|x| x.as_str()).collect()).unwrap_or_default();
        v.extend(r["known_inputs"].as_array().into_iter().flatten().filter_map(|x| x.as_str()));
        out.push_str(&format!(
            "{:<19} {:<17} {:>7.1} {:>7.1} {:>7.1} {:>7.1} {:>7.1} {:>7.2} {:>7.2} {:>7.2} {:>6.2} {:>6.2}",
            r["method"].as_str().unwrap_or(""),
            v.join("+"),
            g("vertex_mm"),
            g("height_mm"),
            g("chest_mm"),
            g("waist_mm"),
            g("hip_mm"),
            g("volume_pct"),
            g("mass_kg"),
            g("pose_deg"),
            g("yaw_deg"),
            r["seconds_per_case"]["median"].as_f64().unwrap_or(f64::NAN) * 1e3
        ));
        out.push('\n');
    }
    out
}
