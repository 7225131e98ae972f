//! [`Session`]: opens and validates a session folder.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use super::SessionError;
use super::manifest::{
    FrameEntry, GROUND_TRUTH_DIR, MANIFEST_FILE, Manifest, OUTPUTS_DIR, camera_dir, parse_manifest,
};
use super::validate::{frame_problems, manifest_problems};
use crate::io::atomic::TEMP_SUFFIX;
use crate::io::depth_png::{ColorImage, DepthImage, decode_color_png, decode_depth_png};

/// What [`Session::inspect`] found: the manifest as written and every
/// problem (empty for a valid session).
#[derive(Debug, Clone)]
pub struct SessionReport {
    /// The parsed manifest.
    pub manifest: Manifest,
    /// Every validation problem, each naming its file or field.
    pub problems: Vec<String>,
    /// Files not listed in the manifest (see [`Session::unlisted_files`]).
    pub unlisted_files: usize,
    /// Leftover `*.tmp` files (see [`Session::temp_files`]).
    pub temp_files: usize,
}

/// A validated session folder.
#[derive(Debug, Clone)]
pub struct Session {
    dir: PathBuf,
    manifest: Manifest,
    unlisted_files: usize,
    temp_files: usize,
    verified: bool,
}

impl Session {
    /// Opens `dir` and validates it fully: format and version, the rig copy,
    /// the shots (indices, cameras, `missing`/`complete`, timestamps strictly
    /// increasing per camera), and every listed frame file (exists, CRC-32
    /// matches, decodes as the right PNG type, size equals its camera's).
    /// All problems are reported at once in [`SessionError::Invalid`].
    pub fn open(dir: &Path) -> Result<Session, SessionError> {
        Session::open_inner(dir, true)
    }

    /// As [`Session::open`] but without reading the frame files (only their
    /// existence is checked): fast for big sessions. [`Session::frame`]
    /// still checks each frame it reads.
    pub fn open_unverified(dir: &Path) -> Result<Session, SessionError> {
        Session::open_inner(dir, false)
    }

    /// Reads and checks `dir` like [`Session::open`] but returns the
    /// problems instead of failing on them, for tools that report a session
    /// as it is (`scanbooth info`). Errors only when there is no readable
    /// manifest at all.
    pub fn inspect(dir: &Path) -> Result<SessionReport, SessionError> {
        Session::check(dir, true)
    }

    fn check(dir: &Path, verify: bool) -> Result<SessionReport, SessionError> {
        let path = dir.join(MANIFEST_FILE);
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound && dir.is_dir() => {
                return Err(SessionError::NoManifest {
                    dir: dir.to_path_buf(),
                });
            }
            Err(source) => return Err(SessionError::Io { path, source }),
        };
        let manifest = parse_manifest(&bytes, &path.display().to_string())?;
        let mut problems = manifest_problems(dir, &manifest);
        if verify {
            problems.extend(frame_problems(dir, &manifest));
        }
        let (unlisted_files, temp_files) = count_unlisted(dir, &manifest)?;
        Ok(SessionReport {
            manifest,
            problems,
            unlisted_files,
            temp_files,
        })
    }

    fn open_inner(dir: &Path, verify: bool) -> Result<Session, SessionError> {
        let report = Session::check(dir, verify)?;
        if !report.problems.is_empty() {
            return Err(SessionError::Invalid {
                path: dir.to_path_buf(),
                problems: report.problems,
            });
        }
        Ok(Session {
            dir: dir.to_path_buf(),
            manifest: report.manifest,
            unlisted_files: report.unlisted_files,
            temp_files: report.temp_files,
            verified: verify,
        })
    }

    /// The session folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Number of acknowledged shots.
    pub fn shot_count(&self) -> usize {
        self.manifest.shots.len()
    }

    /// Whether every frame file was read and checked when opening.
    pub fn verified(&self) -> bool {
        self.verified
    }

    /// Files in the session and `camN` folders that the manifest does not
    /// list (e.g. frames of a shot that a crash kept from being
    /// acknowledged), not counting `*.tmp` files. Not an error.
    pub fn unlisted_files(&self) -> usize {
        self.unlisted_files
    }

    /// Leftover `*.tmp` files of interrupted atomic writes. Ignored.
    pub fn temp_files(&self) -> usize {
        self.temp_files
    }

    /// The manifest entry of `camera`'s frame in shot `shot`, if any.
    pub fn frame_entry(&self, shot: usize, camera: u16) -> Option<&FrameEntry> {
        self.manifest
            .shots
            .get(shot)?
            .frames
            .iter()
            .find(|f| f.camera == camera)
    }

    fn entry_or_err(&self, shot: usize, camera: u16) -> Result<&FrameEntry, SessionError> {
        self.frame_entry(shot, camera)
            .ok_or(SessionError::NoSuchFrame {
                dir: self.dir.clone(),
                shot,
                camera,
            })
    }

    fn read_checked(&self, file: &str, expected: u32) -> Result<Vec<u8>, SessionError> {
        let path = self.dir.join(file);
        let bytes = std::fs::read(&path).map_err(|source| SessionError::Io { path, source })?;
        let found = crc32fast::hash(&bytes);
        if found != expected {
            return Err(SessionError::Checksum {
                file: file.to_string(),
                found,
                expected,
            });
        }
        Ok(bytes)
    }

    /// Reads `camera`'s depth frame of shot `shot`, checking its CRC-32 and
    /// its size against the camera.
    pub fn frame(&self, shot: usize, camera: u16) -> Result<DepthImage, SessionError> {
        let entry = self.entry_or_err(shot, camera)?;
        let bytes = self.read_checked(&entry.file, entry.crc32)?;
        let img = decode_depth_png(&bytes, &entry.file)?;
        if let Some(cam) = self.manifest.rig.cameras.iter().find(|c| c.id == camera)
            && (img.width, img.height) != (cam.width, cam.height)
        {
            return Err(SessionError::FrameSize {
                file: entry.file.clone(),
                camera,
                width: img.width,
                height: img.height,
                expected_width: cam.width,
                expected_height: cam.height,
            });
        }
        Ok(img)
    }

    /// Reads `camera`'s colour frame of shot `shot` (CRC-32 checked);
    /// `Ok(None)` when that frame has no colour.
    pub fn color(&self, shot: usize, camera: u16) -> Result<Option<ColorImage>, SessionError> {
        let entry = self.entry_or_err(shot, camera)?;
        let Some(color) = &entry.color else {
            return Ok(None);
        };
        let bytes = self.read_checked(&color.file, color.crc32)?;
        Ok(Some(decode_color_png(&bytes, &color.file)?))
    }
}

/// Counts (unlisted files, `*.tmp` files) in the session folder and its
/// camera folders. Other folders count as one unlisted entry each.
fn count_unlisted(dir: &Path, m: &Manifest) -> Result<(usize, usize), SessionError> {
    let listed: BTreeSet<&str> = m
        .shots
        .iter()
        .flat_map(|s| s.frames.iter())
        .flat_map(|f| {
            std::iter::once(f.file.as_str()).chain(f.color.as_ref().map(|c| c.file.as_str()))
        })
        .collect();
    let cam_dirs: BTreeSet<String> = m.cameras.iter().map(|&c| camera_dir(c)).collect();
    let (mut unlisted, mut temp) = (0, 0);
    let mut tally = |name: &str| {
        if name.ends_with(TEMP_SUFFIX) {
            temp += 1;
        } else if !listed.contains(name) {
            unlisted += 1;
        }
    };
    for entry in read_dir(dir)? {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name == MANIFEST_FILE
            || ((name == GROUND_TRUTH_DIR || name == OUTPUTS_DIR) && entry.path().is_dir())
        {
            continue;
        }
        if cam_dirs.contains(&name) && entry.path().is_dir() {
            for sub in read_dir(&entry.path())? {
                tally(&format!("{name}/{}", sub.file_name().to_string_lossy()));
            }
        } else {
            tally(&name);
        }
    }
    Ok((unlisted, temp))
}

fn read_dir(dir: &Path) -> Result<Vec<std::fs::DirEntry>, SessionError> {
    let io_err = |source| SessionError::Io {
        path: dir.to_path_buf(),
        source,
    };
    std::fs::read_dir(dir)
        .map_err(io_err)?
        .collect::<Result<Vec<_>, _>>()
        .map_err(io_err)
}
