//! Reading and writing rig files: strict JSON parsing (unknown fields are
//! errors), validation on load, and an atomic save.

use super::{CalibError, Rig};
use serde::de::DeserializeOwned;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

impl Rig {
    /// Parses a rig from JSON text and validates it.
    ///
    /// `source` names where the text came from (a path, `"session.json"`) and
    /// is repeated in every error. Unknown fields are refused
    /// ([`CalibError::Parse`] with the JSON path and serde's list of expected
    /// fields); a rig that parses but breaks validation rules gives
    /// [`CalibError::Invalid`] with every problem.
    pub fn from_json_str(text: &str, source: &str) -> Result<Rig, CalibError> {
        parse_json::<Rig>(text, source)?.validated(source)
    }

    /// `Ok(self)` when valid, else every problem as [`CalibError::Invalid`].
    fn validated(self, source: &str) -> Result<Rig, CalibError> {
        let problems = self.validate();
        if problems.is_empty() {
            Ok(self)
        } else {
            Err(CalibError::Invalid {
                source_name: source.to_string(),
                problems,
            })
        }
    }

    /// Reads, parses and validates a rig file.
    pub fn load(path: &Path) -> Result<Rig, CalibError> {
        Rig::load_unvalidated(path)?.validated(&path.display().to_string())
    }

    /// Reads and parses a rig file (unknown fields are still refused) without
    /// validating it, for tools that report every problem themselves
    /// (`scanbooth info`, `calib check`): call [`Rig::validate`] next.
    pub fn load_unvalidated(path: &Path) -> Result<Rig, CalibError> {
        let text = fs::read_to_string(path).map_err(|source| CalibError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        parse_json(&text, &path.display().to_string())
    }

    /// The rig as pretty-printed JSON (two-space indent, trailing newline), the
    /// format of the shipped `calib/*.json`. Numbers are printed so that they
    /// parse back to the identical `f64`.
    ///
    /// A non-finite number would print as `null` (JSON has no NaN), which does
    /// not parse back: [`Rig::save`] validates first for that reason.
    ///
    /// Arrays of numbers (`volume.min`, each row of `camera_to_world`) are
    /// kept on one line so that a matrix reads as a matrix.
    pub fn to_json_pretty(&self) -> Result<String, CalibError> {
        serde_json::to_string_pretty(self)
            .map(|s| {
                let mut s = inline_scalar_arrays(&s);
                s.push('\n');
                s
            })
            .map_err(|e| CalibError::Serialize {
                rig: self.name.clone(),
                message: e.to_string(),
            })
    }

    /// Validates the rig and writes it to `path` atomically: the JSON goes to a
    /// temporary file in the same folder, which is flushed (fsync) and renamed
    /// over `path`; then the folder is synced. A crash leaves either the old
    /// file or the new one. An invalid rig is refused with
    /// [`CalibError::Invalid`] and nothing is written.
    pub fn save(&self, path: &Path) -> Result<(), CalibError> {
        let problems = self.validate();
        if !problems.is_empty() {
            return Err(CalibError::Invalid {
                source_name: path.display().to_string(),
                problems,
            });
        }
        let text = self.to_json_pretty()?;
        write_atomic(path, text.as_bytes())
    }
}

/// Rewrites every JSON array that holds no string, array or object (only
/// numbers, booleans, null) onto one line: `[\n  1.0,\n  2.0\n]` → `[1.0, 2.0]`.
/// Strings are skipped over (with escapes), so their contents are untouched.
fn inline_scalar_arrays(json: &str) -> String {
    let bytes = json.as_bytes();
    let mut out = String::with_capacity(json.len());
    let mut i = 0;
    let mut copied_to = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'"' => {
                // Skip the string literal.
                i += 1;
                while i < bytes.len() && bytes[i] != b'"' {
                    i += if bytes[i] == b'\\' { 2 } else { 1 };
                }
                i += 1;
            }
            b'[' => {
                let close = bytes[i + 1..]
                    .iter()
                    .position(|&b| matches!(b, b']' | b'[' | b'{' | b'"'))
                    .map(|k| i + 1 + k);
                match close {
                    Some(end) if bytes[end] == b']' => {
                        out.push_str(&json[copied_to..i]);
                        let items: Vec<&str> = json[i + 1..end]
                            .split(',')
                            .map(str::trim)
                            .filter(|t| !t.is_empty())
                            .collect();
                        out.push('[');
                        out.push_str(&items.join(", "));
                        out.push(']');
                        i = end + 1;
                        copied_to = i;
                    }
                    _ => i += 1,
                }
            }
            _ => i += 1,
        }
    }
    out.push_str(json.get(copied_to..).unwrap_or(""));
    out
}

/// Parses `text` as `T`, mapping serde errors to [`CalibError::Parse`] with
/// line, column, JSON path and serde's message.
pub(crate) fn parse_json<T: DeserializeOwned>(text: &str, source: &str) -> Result<T, CalibError> {
    let mut de = serde_json::Deserializer::from_str(text);
    let value: T = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        parse_error(source, path, e.inner())
    })?;
    de.end()
        .map_err(|e| parse_error(source, String::new(), &e))?;
    Ok(value)
}

fn parse_error(source: &str, path: String, err: &serde_json::Error) -> CalibError {
    let full = err.to_string();
    // serde_json appends " at line L column C"; we print the position first.
    let suffix = format!(" at line {} column {}", err.line(), err.column());
    let message = full.strip_suffix(&suffix).unwrap_or(&full).to_string();
    CalibError::Parse {
        source_name: source.to_string(),
        line: err.line(),
        column: err.column(),
        path,
        message,
    }
}

/// Writes `bytes` to `path` through a temporary file in the same folder,
/// fsync and rename. Local to calib (a shared helper comes later).
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CalibError> {
    let io_err = |p: &Path| {
        let p = p.to_path_buf();
        move |source| CalibError::Io { path: p, source }
    };
    let file_name = path.file_name().ok_or_else(|| CalibError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "path has no file name"),
    })?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(file_name);
    tmp_name.push(format!(".{}.tmp", std::process::id()));
    let tmp = dir.join(tmp_name);

    let result = (|| {
        let mut f = fs::File::create(&tmp).map_err(io_err(&tmp))?;
        f.write_all(bytes).map_err(io_err(&tmp))?;
        f.sync_all().map_err(io_err(&tmp))?;
        drop(f);
        fs::rename(&tmp, path).map_err(io_err(path))
    })();
    if result.is_err() {
        // Best effort: do not leave the temporary file behind.
        let _ = fs::remove_file(&tmp);
        return result;
    }
    // Make the rename durable. Opening a folder for sync works on Unix; where
    // it does not, the file itself is already synced.
    if let Ok(d) = fs::File::open(&dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_error_has_position_and_path() {
        let err = parse_json::<Rig>("{\n  \"version\": \"one\"\n}", "x.json").unwrap_err();
        match err {
            CalibError::Parse {
                line,
                column,
                ref path,
                ref message,
                ..
            } => {
                assert_eq!(line, 2);
                assert!(column > 0);
                assert_eq!(path, "version");
                assert!(message.contains("invalid type"), "{message}");
                assert!(!message.contains("at line"), "{message}");
            }
            other => panic!("expected Parse, got {other:?}"),
        }
    }

    #[test]
    fn scalar_arrays_are_inlined_and_strings_untouched() {
        let pretty = "{\n  \"a\": [\n    1.0,\n    -2.5\n  ],\n  \"s\": \"x [\\\" 1,\\n 2 ]\",\n  \"m\": [\n    [\n      0.0\n    ],\n    []\n  ]\n}";
        let inlined = inline_scalar_arrays(pretty);
        assert_eq!(
            inlined,
            "{\n  \"a\": [1.0, -2.5],\n  \"s\": \"x [\\\" 1,\\n 2 ]\",\n  \"m\": [\n    [0.0],\n    []\n  ]\n}"
        );
        let a: serde_json::Value = serde_json::from_str(pretty).unwrap();
        let b: serde_json::Value = serde_json::from_str(&inlined).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn trailing_garbage_is_refused() {
        let rig = crate::calib::booth::booth6(640, 480);
        let mut text = rig.to_json_pretty().unwrap();
        text.push_str("{}");
        let err = Rig::from_json_str(&text, "t.json").unwrap_err();
        assert!(matches!(err, CalibError::Parse { .. }), "{err}");
        assert!(err.to_string().contains("trailing characters"), "{err}");
    }

    #[test]
    fn save_writes_and_leaves_no_temp_file() {
        let dir = std::env::temp_dir().join(format!("scanbooth-calib-save-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("rig.json");
        let rig = crate::calib::booth::booth6(160, 120);
        rig.save(&path).unwrap();
        rig.save(&path).unwrap(); // overwrite
        assert_eq!(Rig::load(&path).unwrap(), rig);
        let names: Vec<_> = fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("rig.json")]);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn save_refuses_invalid_rig_and_writes_nothing() {
        let dir = std::env::temp_dir().join(format!("scanbooth-calib-inv-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("rig.json");
        let mut rig = crate::calib::booth::booth6(160, 120);
        rig.cameras[0].fx = f64::NAN;
        let err = rig.save(&path).unwrap_err();
        assert_eq!(err.problems().len(), 1, "{err}");
        assert!(!path.exists());
        fs::remove_dir_all(&dir).unwrap();
    }
}
