//! MakeHuman's macro modifiers: gender, age, muscle, weight, height,
//! proportions and the three race values → a list of macro targets with
//! weights. The rule is written out with a worked example in docs/body.md
//! ("Macro targets").
//!
//! Each macro variable has *anchors* (values in [0, 1]) each naming a
//! category (`targets/macrodetails/macro.json`, its `parts`: part k runs from
//! category k to k + 1). A value gets hat-function weights: inside the part
//! `[a_k, a_{k+1}]` it falls in, category k weighs `(a_{k+1} − v)/(a_{k+1} − a_k)`
//! and category k + 1 the rest; all others 0. Categories named `""` (the
//! neutral height and proportions) have no target. A combined target's
//! weight is the product of the weights of the categories in its file name;
//! the race weights are the race values divided by their sum.
use super::assets::BodyError;

/// One macro variable: its anchors (ascending, 0 first, 1 last) and the
/// category at each anchor (`""` = neutral, no target).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MacroVariable {
    /// The name, as in `macro.json` (`gender`, `age`, …).
    pub name: &'static str,
    /// Values at which one category has weight 1.
    pub anchors: &'static [f64],
    /// The category at each anchor, as in the target file names.
    pub labels: &'static [&'static str],
}

/// Gender: 0 female, 1 male.
pub const GENDER: MacroVariable = MacroVariable {
    name: "gender",
    anchors: &[0.0, 1.0],
    labels: &["female", "male"],
};
/// Age: 0 = 1 year (baby), 0.1875 = 10 years (child), 0.5 = 25 years
/// (young), 1 = 90 years (old); see [`age_years`].
pub const AGE: MacroVariable = MacroVariable {
    name: "age",
    anchors: &[0.0, 0.1875, 0.5, 1.0],
    labels: &["baby", "child", "young", "old"],
};
/// Muscle: 0 minimal, 0.5 average, 1 maximal.
pub const MUSCLE: MacroVariable = MacroVariable {
    name: "muscle",
    anchors: &[0.0, 0.5, 1.0],
    labels: &["minmuscle", "averagemuscle", "maxmuscle"],
};
/// Weight: 0 minimal, 0.5 average, 1 maximal.
pub const WEIGHT: MacroVariable = MacroVariable {
    name: "weight",
    anchors: &[0.0, 0.5, 1.0],
    labels: &["minweight", "averageweight", "maxweight"],
};
/// Height: 0 minimal, 0.5 neutral (no target), 1 maximal.
pub const HEIGHT: MacroVariable = MacroVariable {
    name: "height",
    anchors: &[0.0, 0.5, 1.0],
    labels: &["minheight", "", "maxheight"],
};
/// Proportions: 0 uncommon, 0.5 neutral (no target), 1 ideal.
pub const PROPORTIONS: MacroVariable = MacroVariable {
    name: "proportions",
    anchors: &[0.0, 0.5, 1.0],
    labels: &["uncommonproportions", "", "idealproportions"],
};
/// The race categories, in file-name spelling.
pub const RACES: [&str; 3] = ["african", "asian", "caucasian"];

/// The six interpolated variables, in the order of [`MacroParams`].
pub const VARIABLES: [MacroVariable; 6] = [GENDER, AGE, MUSCLE, WEIGHT, HEIGHT, PROPORTIONS];

/// Ages in years at the age anchors 0, 0.5 and 1 (MakeHuman's `MIN_AGE`,
/// `MID_AGE`, `MAX_AGE`); the mapping is linear in between.
pub const AGE_YEARS_MIN_MID_MAX: [f64; 3] = [1.0, 25.0, 90.0];

impl MacroVariable {
    /// Hat-function weight of each category at `value` (clamped to [0, 1];
    /// callers validate first). The weights are ≥ 0 and sum to 1.
    pub fn weights(&self, value: f64) -> Vec<f64> {
        let n = self.anchors.len();
        if n < 2 {
            return vec![1.0; n];
        }
        let mut w = vec![0.0; n];
        let v = value.clamp(0.0, 1.0);
        // The part [a_k, a_{k+1}] holding v (the last part holds v = 1).
        let k = self
            .anchors
            .windows(2)
            .position(|p| v < p[1])
            .unwrap_or(n - 2);
        let (lo, hi) = (self.anchors[k], self.anchors[k + 1]);
        let t = (v - lo) / (hi - lo);
        w[k] = 1.0 - t;
        w[k + 1] = t;
        w
    }

    /// `(label, weight)` of the categories with a target and a non-zero
    /// weight at `value`.
    pub fn active(&self, value: f64) -> Vec<(&'static str, f64)> {
        self.labels
            .iter()
            .zip(self.weights(value))
            .filter(|(l, w)| !l.is_empty() && *w != 0.0)
            .map(|(l, w)| (*l, w))
            .collect()
    }
}

/// MakeHuman's macro parameters, each in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MacroParams {
    /// 0 female … 1 male.
    pub gender: f32,
    /// 0 = 1 year, 0.1875 = 10 years, 0.5 = 25 years, 1 = 90 years.
    pub age: f32,
    /// 0 minimal … 0.5 average … 1 maximal muscle.
    pub muscle: f32,
    /// 0 minimal … 0.5 average … 1 maximal weight.
    pub weight: f32,
    /// 0 short … 0.5 neutral … 1 tall.
    pub height: f32,
    /// 0 uncommon … 0.5 neutral … 1 ideal proportions.
    pub proportions: f32,
    /// African share (normalised with the other two).
    pub african: f32,
    /// Asian share (normalised with the other two).
    pub asian: f32,
    /// Caucasian share (normalised with the other two).
    pub caucasian: f32,
}

impl Default for MacroParams {
    /// MakeHuman's defaults: 0.5 for the six variables, 1/3 for each race.
    fn default() -> Self {
        MacroParams {
            gender: 0.5,
            age: 0.5,
            muscle: 0.5,
            weight: 0.5,
            height: 0.5,
            proportions: 0.5,
            african: 1.0 / 3.0,
            asian: 1.0 / 3.0,
            caucasian: 1.0 / 3.0,
        }
    }
}

/// Where a macro target's file lives and which variables its name combines.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MacroFamily {
    /// `macrodetails/{race}-{gender}-{age}`: race × gender × age.
    Race,
    /// `macrodetails/universal-{gender}-{age}-{muscle}-{weight}`.
    Universal,
    /// `macrodetails/height/{gender}-{age}-{muscle}-{weight}-{height}`.
    Height,
    /// `macrodetails/proportions/{gender}-{age}-{muscle}-{weight}-{proportions}`
    /// (no `baby` files exist: babies get no proportions target).
    Proportions,
}

impl MacroFamily {
    /// The family of a target name produced by [`MacroParams::target_weights`].
    pub fn of(rel: &str) -> Option<MacroFamily> {
        let name = rel.strip_prefix("macrodetails/")?;
        Some(if name.starts_with("height/") {
            MacroFamily::Height
        } else if name.starts_with("proportions/") {
            MacroFamily::Proportions
        } else if name.starts_with("universal-") {
            MacroFamily::Universal
        } else {
            MacroFamily::Race
        })
    }
}

impl MacroParams {
    /// The fields as `(name, value)`, in declaration order.
    pub fn fields(&self) -> [(&'static str, f32); 9] {
        [
            ("gender", self.gender),
            ("age", self.age),
            ("muscle", self.muscle),
            ("weight", self.weight),
            ("height", self.height),
            ("proportions", self.proportions),
            ("african", self.african),
            ("asian", self.asian),
            ("caucasian", self.caucasian),
        ]
    }

    /// Every value must be finite and in [0, 1], and the race values must not
    /// all be 0; the error names the field and the value.
    pub fn validate(&self) -> Result<(), BodyError> {
        for (name, v) in self.fields() {
            if !(0.0..=1.0).contains(&v) {
                return Err(BodyError::invalid(format!(
                    "macro parameter `{name}` = {v}: expected a value in [0, 1]"
                )));
            }
        }
        if self.african + self.asian + self.caucasian <= 0.0 {
            return Err(BodyError::invalid(
                "macro parameters `african`, `asian`, `caucasian` are all 0: at least one must be positive",
            ));
        }
        Ok(())
    }

    /// The race weights (african, asian, caucasian): the values divided by
    /// their sum (MakeHuman keeps them normalised). Validate first.
    pub fn race_weights(&self) -> [f64; 3] {
        let v = [
            self.african as f64,
            self.asian as f64,
            self.caucasian as f64,
        ];
        let s: f64 = v.iter().sum();
        if s > 0.0 {
            v.map(|x| x / s)
        } else {
            [1.0 / 3.0; 3]
        }
    }

    /// The macro targets and their weights (names relative to `targets/`,
    /// without extension), zero weights dropped, in a fixed order: race,
    /// universal, height, proportions families, each in file-name order.
    pub fn target_weights(&self) -> Result<Vec<(String, f32)>, BodyError> {
        self.validate()?;
        let g = GENDER.active(self.gender as f64);
        let a = AGE.active(self.age as f64);
        let m = MUSCLE.active(self.muscle as f64);
        let w = WEIGHT.active(self.weight as f64);
        let h = HEIGHT.active(self.height as f64);
        let p = PROPORTIONS.active(self.proportions as f64);
        let races = self.race_weights();
        let mut out = Vec::new();
        let mut push = |name: String, weight: f64| {
            if weight != 0.0 {
                out.push((name, weight as f32));
            }
        };
        for (race, rw) in RACES.iter().zip(races) {
            for (gl, gw) in &g {
                for (al, aw) in &a {
                    push(format!("macrodetails/{race}-{gl}-{al}"), rw * gw * aw);
                }
            }
        }
        // gender × age × muscle × weight, shared by three families.
        let mut gamw = Vec::new();
        for (gl, gw) in &g {
            for (al, aw) in &a {
                for (ml, mw) in &m {
                    for (wl, ww) in &w {
                        gamw.push((*al, format!("{gl}-{al}-{ml}-{wl}"), gw * aw * mw * ww));
                    }
                }
            }
        }
        for (_, stem, wt) in &gamw {
            push(format!("macrodetails/universal-{stem}"), *wt);
        }
        for (_, stem, wt) in &gamw {
            for (hl, hw) in &h {
                push(format!("macrodetails/height/{stem}-{hl}"), wt * hw);
            }
        }
        for (age, stem, wt) in &gamw {
            if *age == "baby" {
                continue; // anny 0.6.2 (like MakeHuman) ships no baby proportions
            }
            for (pl, pw) in &p {
                push(format!("macrodetails/proportions/{stem}-{pl}"), wt * pw);
            }
        }
        Ok(out)
    }
}

/// Age in years of an age value in [0, 1]: 1 + 48·v below 0.5, 25 + 130·(v − 0.5)
/// above (0 → 1, 0.1875 → 10, 0.5 → 25, 1 → 90 years).
pub fn age_years(value: f32) -> f32 {
    let [min, mid, max] = AGE_YEARS_MIN_MID_MAX;
    let v = value as f64;
    let years = if v < 0.5 {
        min + (mid - min) * 2.0 * v
    } else {
        mid + (max - mid) * 2.0 * (v - 0.5)
    };
    years as f32
}

/// The age value of an age in years (the inverse of [`age_years`]); ages
/// outside 1…90 years are an error.
pub fn age_value(years: f32) -> Result<f32, BodyError> {
    let [min, mid, max] = AGE_YEARS_MIN_MID_MAX;
    let y = years as f64;
    if !(min..=max).contains(&y) {
        return Err(BodyError::invalid(format!(
            "age {years} years: expected {min} to {max} years"
        )));
    }
    let v = if y < mid {
        (y - min) / (2.0 * (mid - min))
    } else {
        0.5 + (y - mid) / (2.0 * (max - mid))
    };
    Ok(v as f32)
}

/// Checks that a `macro.json` agrees with the rule above: for each of the six
/// variables, its parts name the same categories in the same order, and each
/// part's `lowest`/`highest` lie within 0.011 of our anchors (the file widens
/// the outer parts to −0.01/1.01 and leaves small gaps at 0.5, e.g.
/// `0.49`/`0.51` for height, to choose a part; the interpolation runs between
/// the anchors). `source` names the file in errors.
pub fn check_macro_json(text: &str, source: &str) -> Result<(), BodyError> {
    let err = |message: String| BodyError::Json {
        file: source.to_string(),
        message,
    };
    let root: serde_json::Value =
        serde_json::from_str(text).map_err(|e| err(format!("not JSON: {e}")))?;
    for var in VARIABLES {
        let path = format!("macrotargets.{}.parts", var.name);
        let parts = root
            .get("macrotargets")
            .and_then(|m| m.get(var.name))
            .and_then(|v| v.get("parts"))
            .and_then(|p| p.as_array())
            .ok_or_else(|| err(format!("`{path}`: missing or not an array")))?;
        if parts.len() + 1 != var.anchors.len() {
            return Err(err(format!(
                "`{path}`: {} parts, expected {}",
                parts.len(),
                var.anchors.len() - 1
            )));
        }
        for (k, part) in parts.iter().enumerate() {
            let field = |f: &str| {
                part.get(f)
                    .ok_or_else(|| err(format!("`{path}[{k}].{f}` missing")))
            };
            let text_field = |f: &str| {
                field(f)?
                    .as_str()
                    .ok_or_else(|| err(format!("`{path}[{k}].{f}`: expected a string")))
            };
            let num_field = |f: &str| {
                field(f)?
                    .as_f64()
                    .ok_or_else(|| err(format!("`{path}[{k}].{f}`: expected a number")))
            };
            for (f, want) in [("low", var.labels[k]), ("high", var.labels[k + 1])] {
                let got = text_field(f)?;
                if got != want {
                    return Err(err(format!(
                        "`{path}[{k}].{f}` = \"{got}\", expected \"{want}\""
                    )));
                }
            }
            for (f, want) in [("lowest", var.anchors[k]), ("highest", var.anchors[k + 1])] {
                let got = num_field(f)?;
                if (got - want).abs() > 0.011 {
                    return Err(err(format!(
                        "`{path}[{k}].{f}` = {got}, expected about {want}"
                    )));
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn weights_of(p: &MacroParams) -> std::collections::HashMap<String, f32> {
        p.target_weights().unwrap().into_iter().collect()
    }

    #[test]
    fn hat_weights_at_anchors_and_between() {
        assert_eq!(AGE.weights(0.0), vec![1.0, 0.0, 0.0, 0.0]);
        assert_eq!(AGE.weights(0.1875), vec![0.0, 1.0, 0.0, 0.0]);
        assert_eq!(AGE.weights(0.5), vec![0.0, 0.0, 1.0, 0.0]);
        assert_eq!(AGE.weights(1.0), vec![0.0, 0.0, 0.0, 1.0]);
        assert_eq!(AGE.weights(0.75), vec![0.0, 0.0, 0.5, 0.5]);
        let w = AGE.weights(0.34375); // halfway child → young
        assert!((w[1] - 0.5).abs() < 1e-12 && (w[2] - 0.5).abs() < 1e-12);
        assert_eq!(MUSCLE.weights(0.25), vec![0.5, 0.5, 0.0]);
        assert_eq!(HEIGHT.active(0.5), vec![]);
        assert_eq!(HEIGHT.active(0.25), vec![("minheight", 0.5)]);
        assert_eq!(PROPORTIONS.active(1.0), vec![("idealproportions", 1.0)]);
    }

    #[test]
    fn validate_names_the_field() {
        let p = MacroParams {
            muscle: 1.5,
            ..Default::default()
        };
        let msg = p.validate().unwrap_err().to_string();
        assert!(msg.contains("`muscle`") && msg.contains("1.5"), "{msg}");
        let p = MacroParams {
            height: f32::NAN,
            ..Default::default()
        };
        assert!(
            p.target_weights()
                .unwrap_err()
                .to_string()
                .contains("`height`")
        );
        let p = MacroParams {
            african: 0.0,
            asian: 0.0,
            caucasian: 0.0,
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("all 0"));
    }

    #[test]
    fn default_weights() {
        let w = weights_of(&MacroParams::default());
        // 6 race targets (3 races × 2 genders, young) + 2 universal.
        assert_eq!(w.len(), 8, "{w:?}");
        assert!((w["macrodetails/caucasian-male-young"] - 1.0 / 6.0).abs() < 1e-7);
        assert_eq!(
            w["macrodetails/universal-female-young-averagemuscle-averageweight"],
            0.5
        );
        assert_eq!(
            w["macrodetails/universal-male-young-averagemuscle-averageweight"],
            0.5
        );
    }

    #[test]
    fn race_values_are_normalised() {
        let w = weights_of(&MacroParams {
            african: 0.4,
            asian: 0.0,
            caucasian: 0.0,
            gender: 1.0,
            ..Default::default()
        });
        assert_eq!(w["macrodetails/african-male-young"], 1.0);
        assert!(
            !w.keys()
                .any(|k| k.contains("asian") || k.contains("caucasian"))
        );
        assert_eq!(w.len(), 2, "{w:?}");
    }

    #[test]
    fn age_years_mapping() {
        assert_eq!(age_years(0.0), 1.0);
        assert_eq!(age_years(0.1875), 10.0);
        assert_eq!(age_years(0.5), 25.0);
        assert_eq!(age_years(1.0), 90.0);
        assert_eq!(age_value(25.0).unwrap(), 0.5);
        assert!((age_value(10.0).unwrap() - 0.1875).abs() < 1e-7);
        assert!((age_value(57.5).unwrap() - 0.75).abs() < 1e-7);
        assert!(
            age_value(0.5)
                .unwrap_err()
                .to_string()
                .contains("0.5 years")
        );
    }

    #[test]
    fn macro_json_mismatch_is_reported_with_path() {
        let bad = r#"{"macrotargets": {"gender": {"parts": [{"lowest": -0.01, "highest": 1.01, "low": "male", "high": "female"}]}}}"#;
        let msg = check_macro_json(bad, "m.json").unwrap_err().to_string();
        assert!(
            msg.contains("m.json") && msg.contains("macrotargets.gender.parts[0].low"),
            "{msg}"
        );
        let msg = check_macro_json("{}", "m.json").unwrap_err().to_string();
        assert!(msg.contains("macrotargets.gender.parts"), "{msg}");
    }
}
