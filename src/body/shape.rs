//! Shape synthesis: the template plus weighted macro targets
//! ([`MacroParams`]) plus signed detail modifiers (torso, hip, stomach, legs,
//! arms, neck, buttocks, pelvis), giving full-mesh positions in metres.
//!
//! A detail modifier pairs two target files, named like MakeHuman's
//! modifiers: `torso/torso-scale-vert-decr|incr` means the files
//! `targets/torso/torso-scale-vert-decr` and `…-incr`. Its value lies in
//! [−1, 1]: a negative value applies the left (`decr`, `in`, `down`,
//! `backward`) target with weight −value, a positive one the right target
//! with weight value.
//!
//! Frames: MakeHuman's (metres, +Y up, facing +Z, centred near the origin).
//! Shaping does not put the body on the floor; [`Template::ground`] does.
use super::assets::{Assets, BodyError};
use super::macros::{MacroParams, check_macro_json};
use super::target::TargetCache;
use super::template::Template;
use crate::geom::TriMesh;
use glam::Vec3;

/// The detail folders `fixtures/makehuman/fetch` extracts.
pub const DETAIL_FOLDERS: [&str; 8] = [
    "torso", "hip", "stomach", "legs", "arms", "neck", "buttocks", "pelvis",
];

/// The (negative, positive) suffix pairs of detail target files.
pub const DETAIL_SUFFIX_PAIRS: [(&str, &str); 4] = [
    ("decr", "incr"),
    ("in", "out"),
    ("down", "up"),
    ("backward", "forward"),
];

/// What to shape: macro values plus detail modifier values.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShapeParams {
    /// The macro parameters.
    pub macros: MacroParams,
    /// `(modifier name, value in [−1, 1])`, names as in
    /// [`Shaper::detail_names`]; applied in this order.
    pub details: Vec<(String, f32)>,
}

/// Shapes bodies from one template and a shared target cache.
#[derive(Debug)]
pub struct Shaper {
    template: Template,
    cache: TargetCache,
    details: Vec<String>,
}

impl Shaper {
    /// Loads the template, checks `macro.json` against the macro rule, and
    /// lists the detail modifiers found in the detail folders. Targets are
    /// read on first use and kept.
    pub fn new(assets: &Assets) -> Result<Shaper, BodyError> {
        let template = Template::load(assets)?;
        let macro_json = assets.macro_json();
        let text = std::fs::read_to_string(&macro_json).map_err(|source| BodyError::Io {
            file: macro_json.clone(),
            source,
        })?;
        check_macro_json(&text, &macro_json.display().to_string())?;
        let details = list_detail_modifiers(assets)?;
        let cache = TargetCache::new(assets.clone(), template.full_vertex_count());
        Ok(Shaper {
            template,
            cache,
            details,
        })
    }

    /// The template.
    pub fn template(&self) -> &Template {
        &self.template
    }

    /// The target cache.
    pub fn cache(&self) -> &TargetCache {
        &self.cache
    }

    /// The detail modifier names (`folder/stem-neg|pos`), sorted.
    pub fn detail_names(&self) -> &[String] {
        &self.details
    }

    /// The targets and weights `params` applies, in application order:
    /// the macro targets, then one target per non-zero detail.
    pub fn target_weights(&self, params: &ShapeParams) -> Result<Vec<(String, f32)>, BodyError> {
        let mut out = params.macros.target_weights()?;
        for (name, value) in &params.details {
            if !self.details.iter().any(|d| d == name) {
                return Err(BodyError::invalid(format!(
                    "unknown detail modifier `{name}` (expected a name like `torso/torso-scale-vert-decr|incr`; {} known)",
                    self.details.len()
                )));
            }
            if !(-1.0..=1.0).contains(value) {
                return Err(BodyError::invalid(format!(
                    "detail modifier `{name}` = {value}: expected a value in [-1, 1]"
                )));
            }
            if *value == 0.0 {
                continue;
            }
            let (base, sides) = name.rsplit_once('-').unwrap_or((name, ""));
            let (neg, pos) = sides.split_once('|').unwrap_or((sides, sides));
            let side = if *value < 0.0 { neg } else { pos };
            out.push((format!("{base}-{side}"), value.abs()));
        }
        Ok(out)
    }

    /// Full-mesh positions (metres, MakeHuman's frame, not grounded) of the
    /// body `params` describes: template + Σ weight × target.
    pub fn shape(&self, params: &ShapeParams) -> Result<Vec<Vec3>, BodyError> {
        let mut positions = self.template.full_positions().to_vec();
        for (rel, weight) in self.target_weights(params)? {
            self.cache.get(&rel)?.apply(&mut positions, weight);
        }
        Ok(positions)
    }

    /// The shaped skin as a mesh (metres, MakeHuman's frame, not grounded).
    pub fn body(&self, params: &ShapeParams) -> Result<TriMesh, BodyError> {
        self.template.body_mesh(&self.shape(params)?)
    }

    /// The shaped full mesh put on the floor ([`Template::ground`]): the
    /// lowest skin vertex at y = 0.
    pub fn shape_grounded(&self, params: &ShapeParams) -> Result<Vec<Vec3>, BodyError> {
        let mut p = self.shape(params)?;
        self.template.ground(&mut p)?;
        Ok(p)
    }
}

/// The detail modifiers in [`DETAIL_FOLDERS`]: each pair of files
/// `stem-neg` / `stem-pos` ([`DETAIL_SUFFIX_PAIRS`]) is one modifier
/// `folder/stem-neg|pos`. A file without its partner is an error.
pub fn list_detail_modifiers(assets: &Assets) -> Result<Vec<String>, BodyError> {
    let mut names = Vec::new();
    for folder in DETAIL_FOLDERS {
        let dir = assets.targets_dir().join(folder);
        let io_err = |source| BodyError::Io {
            file: dir.clone(),
            source,
        };
        let mut stems = Vec::new();
        for entry in std::fs::read_dir(&dir).map_err(io_err)? {
            let entry = entry.map_err(io_err)?;
            let file = entry.file_name();
            if let Some(stem) = file.to_str().and_then(|f| f.strip_suffix(".target.gz")) {
                stems.push(stem.to_string());
            }
        }
        stems.sort();
        let mut used = vec![false; stems.len()];
        for i in 0..stems.len() {
            for (neg, pos) in DETAIL_SUFFIX_PAIRS {
                let Some(base) = stems[i].strip_suffix(&format!("-{neg}")) else {
                    continue;
                };
                let partner = format!("{base}-{pos}");
                if let Ok(j) = stems.binary_search(&partner) {
                    used[i] = true;
                    used[j] = true;
                    names.push(format!("{folder}/{base}-{neg}|{pos}"));
                }
            }
        }
        if let Some(k) = used.iter().position(|u| !u) {
            return Err(BodyError::invalid(format!(
                "{}: detail target `{}` has no partner (expected pairs -decr/-incr, -in/-out, -down/-up, -backward/-forward)",
                dir.display(),
                stems[k]
            )));
        }
    }
    names.sort();
    Ok(names)
}
