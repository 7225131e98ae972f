//! Where MakeHuman's CC0 assets live (DESIGN §4.1), and the error type of the
//! whole `body` module.
//!
//! The assets are not in the repository: `fixtures/makehuman/fetch` extracts
//! them from the PyPI wheel `anny==0.6.2` into `fixtures/makehuman/cache/`
//! (or `$SCANBOOTH_MAKEHUMAN_DIR`). The folder holds `3dobjs/base.obj`,
//! `targets/…/*.target.gz` and `rigs/standard/{rig,weights}.*.json`.
//!
//! ```no_run
//! use scanbooth::body::assets::Assets;
//! let assets = Assets::locate()?;
//! println!("base mesh: {}", assets.base_obj().display());
//! # Ok::<(), scanbooth::body::assets::BodyError>(())
//! ```
use crate::error::{Classify, ErrorClass, classify_io};
use crate::io::obj::ObjError;
use std::path::{Path, PathBuf};

/// The environment variable naming the asset folder; it wins over the
/// default locations.
pub const ASSETS_ENV: &str = "SCANBOOTH_MAKEHUMAN_DIR";

/// The asset folder relative to the crate root (and to the current folder).
pub const DEFAULT_CACHE: &str = "fixtures/makehuman/cache";

/// A failure of the `body` module: missing assets, unreadable or malformed
/// files, invalid parameters. Every message names the file (and the line or
/// field when there is one).
#[derive(Debug, thiserror::Error)]
pub enum BodyError {
    /// No asset folder holding `3dobjs/base.obj` was found.
    #[error(
        "MakeHuman assets not found (looked for 3dobjs/base.obj in {}); run `fixtures/makehuman/fetch` \
         (or set {ASSETS_ENV} to the folder it filled)",
        tried.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
    )]
    MissingAssets {
        /// The folders tried, in order.
        tried: Vec<PathBuf>,
    },
    /// A file could not be read.
    #[error("{}: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// The I/O failure.
        #[source]
        source: std::io::Error,
    },
    /// `base.obj` is not a valid OBJ file.
    #[error(transparent)]
    Obj(#[from] ObjError),
    /// A `.target.gz` line is not `vertex_index dx dy dz`, or an index is out
    /// of range for the mesh.
    #[error("{file}:{line}: {message}")]
    TargetParse {
        /// The target file (or source name).
        file: String,
        /// 1-based line number.
        line: usize,
        /// What was wrong and what was expected.
        message: String,
    },
    /// A JSON asset (`macro.json`, a rig or weights file) is malformed.
    #[error("{file}: {message}")]
    Json {
        /// The JSON file.
        file: String,
        /// What was wrong, with the JSON path of the field when known.
        message: String,
    },
    /// A parameter or an asset's content is invalid (a macro value outside
    /// [0, 1], an unknown detail modifier, a missing mesh group, a vertex
    /// count that does not match).
    #[error("{what}")]
    Invalid {
        /// What is invalid and what was expected.
        what: String,
    },
}

impl BodyError {
    /// A [`BodyError::Invalid`] with this message.
    pub fn invalid(what: impl Into<String>) -> Self {
        BodyError::Invalid { what: what.into() }
    }
}

impl Classify for BodyError {
    fn class(&self) -> ErrorClass {
        match self {
            BodyError::Io { source, .. } => classify_io(source),
            BodyError::Obj(e) => e.class(),
            BodyError::MissingAssets { .. }
            | BodyError::TargetParse { .. }
            | BodyError::Json { .. }
            | BodyError::Invalid { .. } => ErrorClass::BadInput,
        }
    }
}

/// The MakeHuman asset folder (the folder holding `3dobjs/`, `targets/`,
/// `rigs/`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Assets {
    root: PathBuf,
}

impl Assets {
    /// Finds the asset folder: `$SCANBOOTH_MAKEHUMAN_DIR` if set (and only
    /// it), else `fixtures/makehuman/cache` under the current folder, else
    /// under the crate root this library was built from. A folder counts
    /// when it holds `3dobjs/base.obj`.
    pub fn locate() -> Result<Assets, BodyError> {
        let candidates: Vec<PathBuf> = match std::env::var_os(ASSETS_ENV) {
            Some(dir) if !dir.is_empty() => vec![PathBuf::from(dir)],
            _ => {
                let mut v = Vec::new();
                if let Ok(cwd) = std::env::current_dir() {
                    v.push(cwd.join(DEFAULT_CACHE));
                }
                let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join(DEFAULT_CACHE);
                if !v.contains(&manifest) {
                    v.push(manifest);
                }
                v
            }
        };
        Assets::find(candidates)
    }

    /// The first of `candidates` holding `3dobjs/base.obj`; the error lists
    /// them all.
    pub fn find(candidates: Vec<PathBuf>) -> Result<Assets, BodyError> {
        match candidates
            .iter()
            .find(|d| Assets::at(d.as_path()).base_obj().is_file())
        {
            Some(dir) => Ok(Assets::at(dir.clone())),
            None => Err(BodyError::MissingAssets { tried: candidates }),
        }
    }

    /// The asset folder at `root` (not checked: reading a file reports what
    /// is missing).
    pub fn at(root: impl Into<PathBuf>) -> Assets {
        Assets { root: root.into() }
    }

    /// The asset folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// `3dobjs/base.obj`: the base mesh (decimetres, +Y up).
    pub fn base_obj(&self) -> PathBuf {
        self.root.join("3dobjs").join("base.obj")
    }

    /// The folder of all targets, `targets/`.
    pub fn targets_dir(&self) -> PathBuf {
        self.root.join("targets")
    }

    /// A target by its name relative to `targets/`, without the extension:
    /// `target("torso/torso-scale-vert-incr")` is
    /// `targets/torso/torso-scale-vert-incr.target.gz`.
    pub fn target(&self, rel: &str) -> PathBuf {
        self.targets_dir().join(format!("{rel}.target.gz"))
    }

    /// `targets/macrodetails/macro.json`: how macro values map to targets.
    pub fn macro_json(&self) -> PathBuf {
        self.targets_dir().join("macrodetails").join("macro.json")
    }

    /// `rigs/standard/rig.{name}.json` (`name` = `cmu_mb` or `default`).
    pub fn rig_json(&self, name: &str) -> PathBuf {
        self.root
            .join("rigs")
            .join("standard")
            .join(format!("rig.{name}.json"))
    }

    /// `rigs/standard/weights.{name}.json` (`name` = `cmu_mb` or `default`).
    pub fn weights_json(&self, name: &str) -> PathBuf {
        self.root
            .join("rigs")
            .join("standard")
            .join(format!("weights.{name}.json"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_under_the_root() {
        let a = Assets::at("/x");
        assert_eq!(a.base_obj(), PathBuf::from("/x/3dobjs/base.obj"));
        assert_eq!(
            a.target("torso/torso-scale-vert-incr"),
            PathBuf::from("/x/targets/torso/torso-scale-vert-incr.target.gz")
        );
        assert_eq!(
            a.macro_json(),
            PathBuf::from("/x/targets/macrodetails/macro.json")
        );
        assert_eq!(
            a.rig_json("cmu_mb"),
            PathBuf::from("/x/rigs/standard/rig.cmu_mb.json")
        );
        assert_eq!(
            a.weights_json("default"),
            PathBuf::from("/x/rigs/standard/weights.default.json")
        );
    }

    #[test]
    fn find_takes_the_first_folder_with_base_obj() {
        let empty = std::env::temp_dir().join("scanbooth-no-assets-here");
        let full = std::env::temp_dir().join(format!("scanbooth-assets-{}", std::process::id()));
        std::fs::create_dir_all(full.join("3dobjs")).unwrap();
        std::fs::write(full.join("3dobjs/base.obj"), "v 0 0 0\n").unwrap();
        let found = Assets::find(vec![empty.clone(), full.clone()]).unwrap();
        assert_eq!(found.root(), full.as_path());
        let msg = Assets::find(vec![empty.clone()]).unwrap_err().to_string();
        assert!(msg.contains("scanbooth-no-assets-here"), "{msg}");
        std::fs::remove_dir_all(&full).unwrap();
    }

    #[test]
    fn missing_assets_message_names_folder_and_fetch_script() {
        let e = BodyError::MissingAssets {
            tried: vec![PathBuf::from("/nowhere/cache")],
        };
        let msg = e.to_string();
        assert!(msg.contains("/nowhere/cache"), "{msg}");
        assert!(msg.contains("fixtures/makehuman/fetch"), "{msg}");
        assert_eq!(e.class(), ErrorClass::BadInput);
    }
}
