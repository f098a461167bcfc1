//! The MakeHuman macro phenotype: the user's knobs and how MakeHuman turns them into
//! blend weights of its macro targets (`targets/macrodetails/macro.json` and
//! MakeHuman's `human.py`).
//!
//! Every parameter is a number in [0, 1]; see [`PARAMETERS`] for each one's meaning.
//! A macro target is named by the variations it belongs to (e.g.
//! `female-young-averagemuscle-maxweight-maxheight`); its weight is the product of
//! those variations' weights, each a piecewise-linear "hat" of one parameter.

use std::fmt;

/// One user-facing phenotype parameter.
#[derive(Clone, Copy, Debug)]
pub struct ParameterInfo {
    pub name: &'static str,
    pub default: f64,
    pub min: f64,
    pub max: f64,
    pub meaning: &'static str,
}

/// The phenotype parameters, their ranges and meanings.
pub const PARAMETERS: [ParameterInfo; 10] = [
    ParameterInfo {
        name: "gender",
        default: 0.5,
        min: 0.0,
        max: 1.0,
        meaning: "0 = female, 1 = male, 0.5 = androgynous average",
    },
    ParameterInfo {
        name: "age",
        default: 0.5,
        min: MIN_AGE,
        max: 1.0,
        meaning: "0.1875 = 11 y, 0.5 = 25 y, 1 = 90 y (piecewise linear in years); adults are >= 0.34375 (18 y)",
    },
    ParameterInfo {
        name: "muscle",
        default: 0.5,
        min: 0.0,
        max: 1.0,
        meaning: "0 = minimum, 0.5 = average, 1 = maximum muscle tone",
    },
    ParameterInfo {
        name: "weight",
        default: 0.5,
        min: 0.0,
        max: 1.0,
        meaning: "0 = minimum, 0.5 = average, 1 = maximum body fat / mass",
    },
    ParameterInfo {
        name: "height",
        default: 0.5,
        min: 0.0,
        max: 1.0,
        meaning: "0 = shortest, 0.5 = average, 1 = tallest for the gender and age",
    },
    ParameterInfo {
        name: "proportions",
        default: 0.5,
        min: 0.0,
        max: 1.0,
        meaning: "0 = uncommon, 0.5 = neutral, 1 = idealised body proportions",
    },
    ParameterInfo {
        name: "cupsize",
        default: 0.5,
        min: 0.0,
        max: 1.0,
        meaning: "breast size (female bodies only): 0 = minimum, 0.5 = average, 1 = maximum",
    },
    ParameterInfo {
        name: "firmness",
        default: 0.5,
        min: 0.0,
        max: 1.0,
        meaning: "breast firmness (female bodies only): 0 = minimum, 0.5 = average, 1 = maximum",
    },
    ParameterInfo {
        name: "african",
        default: 1.0 / 3.0,
        min: 0.0,
        max: 1.0,
        meaning: "ethnic mix weight; african, asian and caucasian are normalised to sum 1",
    },
    ParameterInfo { name: "asian", default: 1.0 / 3.0, min: 0.0, max: 1.0, meaning: "ethnic mix weight (see african)" },
];

/// The third ethnic-mix weight (kept out of [`PARAMETERS`] only for array length symmetry).
pub const CAUCASIAN: ParameterInfo = ParameterInfo {
    name: "caucasian",
    default: 1.0 / 3.0,
    min: 0.0,
    max: 1.0,
    meaning: "ethnic mix weight (see african)",
};

/// The youngest supported age parameter (11 years): the compact default model leaves
/// MakeHuman's baby targets out.
pub const MIN_AGE: f64 = 0.1875;

/// The adult box: ranges `(name, min, max)` in which MakeHuman's macro targets give
/// realistic adult bodies. Outside it the targets still blend, but the extremes are
/// not adults: ages below 0.5 (25 y) mix in the child targets, and MakeHuman's height
/// targets scale the whole body (height 0 gives a 1.2 m, 1 a 2.45 m person).
/// Samplers of adult bodies draw from this box.
pub const ADULT_RANGES: [(&str, f64, f64); 5] = [
    ("age", 0.5, 0.875),
    ("height", 0.40, 0.70),
    ("muscle", 0.0, 1.0),
    ("weight", 0.1, 1.0),
    ("proportions", 0.0, 1.0),
];

/// Every parameter name, in order.
pub fn parameter_infos() -> Vec<ParameterInfo> {
    let mut v = PARAMETERS.to_vec();
    v.push(CAUCASIAN);
    v
}

/// A macro phenotype (all values in [0, 1]; `age` in [`MIN_AGE`], 1]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Phenotype {
    pub gender: f64,
    pub age: f64,
    pub muscle: f64,
    pub weight: f64,
    pub height: f64,
    pub proportions: f64,
    pub cupsize: f64,
    pub firmness: f64,
    pub african: f64,
    pub asian: f64,
    pub caucasian: f64,
}

impl Default for Phenotype {
    fn default() -> Self {
        Self {
            gender: 0.5,
            age: 0.5,
            muscle: 0.5,
            weight: 0.5,
            height: 0.5,
            proportions: 0.5,
            cupsize: 0.5,
            firmness: 0.5,
            african: 1.0 / 3.0,
            asian: 1.0 / 3.0,
            caucasian: 1.0 / 3.0,
        }
    }
}

/// A phenotype parameter that is unknown or out of its range.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PhenotypeError {
    #[error(
        "unknown phenotype parameter '{0}' (known: gender, age, muscle, weight, height, proportions, cupsize, firmness, african, asian, caucasian)"
    )]
    Unknown(String),
    #[error("phenotype parameter {name}={value} is out of range [{min}, {max}]")]
    OutOfRange { name: String, value: f64, min: f64, max: f64 },
    #[error("phenotype term '{0}' is not NAME=VALUE with a number")]
    Syntax(String),
    #[error("ethnic mix african + asian + caucasian must be positive")]
    ZeroEthnicMix,
}

impl Phenotype {
    /// The average adult male (gender 1, everything else at its default).
    pub fn average_male() -> Self {
        Self { gender: 1.0, ..Self::default() }
    }
    /// The average adult female (gender 0, everything else at its default).
    pub fn average_female() -> Self {
        Self { gender: 0.0, ..Self::default() }
    }

    fn slot(&mut self, name: &str) -> Option<&mut f64> {
        Some(match name {
            "gender" => &mut self.gender,
            "age" => &mut self.age,
            "muscle" => &mut self.muscle,
            "weight" => &mut self.weight,
            "height" => &mut self.height,
            "proportions" => &mut self.proportions,
            "cupsize" => &mut self.cupsize,
            "firmness" => &mut self.firmness,
            "african" => &mut self.african,
            "asian" => &mut self.asian,
            "caucasian" => &mut self.caucasian,
            _ => return None,
        })
    }

    /// Sets one parameter by name, checking its range.
    pub fn set(&mut self, name: &str, value: f64) -> Result<(), PhenotypeError> {
        let info = parameter_infos()
            .into_iter()
            .find(|p| p.name == name)
            .ok_or_else(|| PhenotypeError::Unknown(name.to_string()))?;
        if !value.is_finite() || value < info.min || value > info.max {
            return Err(PhenotypeError::OutOfRange { name: name.to_string(), value, min: info.min, max: info.max });
        }
        if let Some(slot) = self.slot(name) {
            *slot = value;
        }
        Ok(())
    }

    /// Parses `gender=0.1,weight=0.8` on top of the defaults.
    pub fn parse(spec: &str) -> Result<Self, PhenotypeError> {
        let mut p = Self::default();
        for term in spec.split(',').map(str::trim).filter(|t| !t.is_empty()) {
            let (name, value) = term.split_once('=').ok_or_else(|| PhenotypeError::Syntax(term.to_string()))?;
            let value: f64 = value.trim().parse().map_err(|_| PhenotypeError::Syntax(term.to_string()))?;
            p.set(name.trim(), value)?;
        }
        p.validate()?;
        Ok(p)
    }

    /// Checks every range and a positive ethnic mix.
    pub fn validate(&self) -> Result<(), PhenotypeError> {
        let mut copy = *self;
        for info in parameter_infos() {
            let value = copy.slot(info.name).map(|v| *v).unwrap_or(f64::NAN);
            if !value.is_finite() || value < info.min || value > info.max {
                return Err(PhenotypeError::OutOfRange {
                    name: info.name.to_string(),
                    value,
                    min: info.min,
                    max: info.max,
                });
            }
        }
        if self.african + self.asian + self.caucasian <= 0.0 {
            return Err(PhenotypeError::ZeroEthnicMix);
        }
        Ok(())
    }

    /// Age in years (MakeHuman's mapping: 0.1875 → 11, 0.5 → 25, 1 → 90).
    pub fn age_years(&self) -> f64 {
        if self.age < MIN_AGE {
            1.0 + self.age / MIN_AGE * 10.0
        } else if self.age < 0.5 {
            11.0 + (self.age - MIN_AGE) / (0.5 - MIN_AGE) * 14.0
        } else {
            25.0 + (self.age - 0.5) * 2.0 * 65.0
        }
    }

    /// The age parameter of an age in years (inverse of [`Phenotype::age_years`]).
    pub fn age_from_years(years: f64) -> f64 {
        if years < 11.0 {
            (years - 1.0) / 10.0 * MIN_AGE
        } else if years < 25.0 {
            MIN_AGE + (years - 11.0) / 14.0 * (0.5 - MIN_AGE)
        } else {
            0.5 + (years - 25.0) / 130.0
        }
    }

    /// The same body with the ethnic mix scaled to sum 1 (the body depends only on
    /// the ratios), so that two phenotypes' sliders can be compared directly.
    pub fn with_ethnic_mix_normalised(&self) -> Phenotype {
        let sum = self.african + self.asian + self.caucasian;
        if sum <= 0.0 {
            return *self;
        }
        Phenotype { african: self.african / sum, asian: self.asian / sum, caucasian: self.caucasian / sum, ..*self }
    }

    /// Weight of one macro variation (e.g. `"female"`, `"young"`, `"maxweight"`),
    /// as MakeHuman's `human.py` computes it; `None` for an unknown name.
    pub fn variation_weight(&self, variation: &str) -> Option<f64> {
        let hat3 = |v: f64| -> [f64; 3] {
            let max = (2.0 * v - 1.0).max(0.0);
            let min = (1.0 - 2.0 * v).max(0.0);
            [min, 1.0 - min - max, max]
        };
        let age = self.age_weights();
        let ethnic_sum = self.african + self.asian + self.caucasian;
        Some(match variation {
            "female" => 1.0 - self.gender,
            "male" => self.gender,
            "baby" => age[0],
            "child" => age[1],
            "young" => age[2],
            "old" => age[3],
            "minmuscle" => hat3(self.muscle)[0],
            "averagemuscle" => hat3(self.muscle)[1],
            "maxmuscle" => hat3(self.muscle)[2],
            "minweight" => hat3(self.weight)[0],
            "averageweight" => hat3(self.weight)[1],
            "maxweight" => hat3(self.weight)[2],
            "minheight" => hat3(self.height)[0],
            "maxheight" => hat3(self.height)[2],
            "uncommonproportions" => hat3(self.proportions)[0],
            "idealproportions" => hat3(self.proportions)[2],
            "mincup" => hat3(self.cupsize)[0],
            "averagecup" => hat3(self.cupsize)[1],
            "maxcup" => hat3(self.cupsize)[2],
            "minfirmness" => hat3(self.firmness)[0],
            "averagefirmness" => hat3(self.firmness)[1],
            "maxfirmness" => hat3(self.firmness)[2],
            "african" => self.african / ethnic_sum,
            "asian" => self.asian / ethnic_sum,
            "caucasian" => self.caucasian / ethnic_sum,
            "universal" => 1.0,
            _ => return None,
        })
    }

    /// Weights of the age anchors `[baby, child, young, old]` (MakeHuman `_setAgeVals`).
    fn age_weights(&self) -> [f64; 4] {
        let a = self.age;
        if a < 0.5 {
            let young = ((a - MIN_AGE) / (0.5 - MIN_AGE)).max(0.0);
            let baby = (1.0 - a / MIN_AGE).max(0.0);
            let child = (a / MIN_AGE).min(1.0) - young;
            [baby, child.max(0.0), young, 0.0]
        } else {
            let old = 2.0 * a - 1.0;
            [0.0, 0.0, 1.0 - old, old]
        }
    }

    /// Weight of a macro target named by its variations: the product of their weights.
    pub fn target_weight(&self, variations: &[String]) -> f64 {
        variations.iter().map(|v| self.variation_weight(v).unwrap_or(0.0)).product()
    }
}

impl fmt::Display for Phenotype {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "gender={:.3},age={:.3},muscle={:.3},weight={:.3},height={:.3},proportions={:.3},cupsize={:.3},firmness={:.3},african={:.3},asian={:.3},caucasian={:.3}",
            self.gender,
            self.age,
            self.muscle,
            self.weight,
            self.height,
            self.proportions,
            self.cupsize,
            self.firmness,
            self.african,
            self.asian,
            self.caucasian
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_are_partitions_of_unity() {
        for &v in &[0.0, 0.2, 0.5, 0.77, 1.0] {
            let p = Phenotype { muscle: v, weight: v, age: MIN_AGE + v * (1.0 - MIN_AGE), ..Default::default() };
            let m: f64 =
                ["minmuscle", "averagemuscle", "maxmuscle"].iter().map(|n| p.variation_weight(n).expect("known")).sum();
            assert!((m - 1.0).abs() < 1e-12);
            let a: f64 = ["baby", "child", "young", "old"].iter().map(|n| p.variation_weight(n).expect("known")).sum();
            assert!((a - 1.0).abs() < 1e-12, "age {v}: {a}");
        }
        let p = Phenotype::default();
        assert_eq!(p.variation_weight("minheight"), Some(0.0));
        assert_eq!(p.variation_weight("maxheight"), Some(0.0));
        assert_eq!(p.variation_weight("young"), Some(1.0));
        // Normalising the ethnic mix leaves every variation weight, so the body, alone.
        let raw = Phenotype { african: 0.454, asian: 0.441, caucasian: 0.825, ..Default::default() };
        let n = raw.with_ethnic_mix_normalised();
        assert!((n.african + n.asian + n.caucasian - 1.0).abs() < 1e-12);
        for v in ["african", "asian", "caucasian", "female", "young"] {
            assert!(
                (n.variation_weight(v).expect("known") - raw.variation_weight(v).expect("known")).abs() < 1e-12,
                "{v}"
            );
        }
    }

    #[test]
    fn parse_and_errors() {
        let p = Phenotype::parse("gender=0.1, weight=0.8,height=0.6").expect("valid");
        assert_eq!((p.gender, p.weight, p.height), (0.1, 0.8, 0.6));
        assert!(matches!(Phenotype::parse("girth=0.3"), Err(PhenotypeError::Unknown(_))));
        assert!(matches!(Phenotype::parse("weight=1.3"), Err(PhenotypeError::OutOfRange { .. })));
        assert!(matches!(Phenotype::parse("age=0.1"), Err(PhenotypeError::OutOfRange { .. })));
        assert!(matches!(Phenotype::parse("weight=heavy"), Err(PhenotypeError::Syntax(_))));
        assert!(matches!(Phenotype::parse("weight=NaN"), Err(PhenotypeError::OutOfRange { .. })));
        assert!(matches!(Phenotype::parse("african=0,asian=0,caucasian=0"), Err(PhenotypeError::ZeroEthnicMix)));
        for years in [11.0, 18.0, 25.0, 40.0, 90.0] {
            let a = Phenotype::age_from_years(years);
            let p = Phenotype { age: a, ..Default::default() };
            assert!((p.age_years() - years).abs() < 1e-9);
        }
    }
}
