//! Reading back an estimate's `result.json` (CONVENTIONS.md): the numbers that
//! `weight-change` compares. Every value is checked; nothing is trusted.

/// The girths compared, as result.json names them: (short name, key).
pub const GIRTHS: [(&str, &str); 6] = [
    ("chest", "chest_circ_m"),
    ("waist", "waist_circ_m"),
    ("hip", "hip_circ_m"),
    ("neck", "neck_circ_m"),
    ("upper_arm", "upper_arm_circ_m"),
    ("thigh", "thigh_circ_m"),
];

/// One estimate's numbers (m, L, kg/L).
#[derive(Clone, Debug, PartialEq)]
pub struct EstimateSummary {
    pub height_m: f64,
    pub volume_l: f64,
    /// Standard deviation of the volume from the fit's shape uncertainty, when given.
    pub volume_sd_l: Option<f64>,
    pub density_kg_per_l: f64,
    /// The [`GIRTHS`] in order; `None` where absent or not a finite number.
    pub girths_m: Vec<Option<f64>>,
}

/// Why a result.json cannot be used.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ResultError {
    #[error("malformed JSON: {0}")]
    Json(String),
    #[error("no number \"{0}\"")]
    Missing(String),
    #[error("\"{key}\" is {value}, expected a positive number")]
    NotPositive { key: String, value: f64 },
}

/// Parses result.json text.
pub fn parse_result(text: &str) -> Result<EstimateSummary, ResultError> {
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| ResultError::Json(e.to_string()))?;
    let number = |key: &str| -> Result<f64, ResultError> {
        let x = v.get(key).and_then(serde_json::Value::as_f64).ok_or_else(|| ResultError::Missing(key.into()))?;
        if !x.is_finite() || x <= 0.0 {
            return Err(ResultError::NotPositive { key: key.into(), value: x });
        }
        Ok(x)
    };
    Ok(EstimateSummary {
        height_m: number("height_m")?,
        volume_l: number("volume_l")?,
        density_kg_per_l: number("density_kg_per_l")?,
        volume_sd_l: v.get("volume_sd_l").and_then(serde_json::Value::as_f64).filter(|x| x.is_finite() && *x >= 0.0),
        girths_m: GIRTHS
            .iter()
            .map(|(_, k)| v.get(*k).and_then(serde_json::Value::as_f64).filter(|x| x.is_finite()))
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_numbers_and_refuses_bad_ones() {
        let r = parse_result(r#"{"height_m": 1.7, "volume_l": 70, "density_kg_per_l": 1.01, "waist_circ_m": 0.8}"#)
            .expect("parses");
        assert_eq!(r.girths_m[1], Some(0.8));
        assert_eq!(r.volume_sd_l, None);
        assert!(matches!(parse_result("{"), Err(ResultError::Json(_))));
        assert_eq!(parse_result(r#"{"height_m": 1.7}"#), Err(ResultError::Missing("volume_l".into())));
        assert!(matches!(
            parse_result(r#"{"height_m": -1, "volume_l": 70, "density_kg_per_l": 1}"#),
            Err(ResultError::NotPositive { .. })
        ));
    }
}
