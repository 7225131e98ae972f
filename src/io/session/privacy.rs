//! A customer's data on request: [`purge`] removes a session folder (and
//! the output folders derived from it), [`anonymize`] copies a session for
//! sharing without its colour frames and identifying metadata.
//!
//! **Purge.** Every regular file below the folder is overwritten with zeros
//! over its whole length and fsynced before it is unlinked; then the folders
//! are removed bottom-up and the parent folder is fsynced. On a
//! copy-on-write or log-structured file system, or an SSD that remaps
//! blocks, the old blocks may survive the overwrite: full-disk encryption is
//! what makes deletion final there (`docs/operator.md`). A folder is only
//! purged when it is recognisably ours: a session (its `session.json` says
//! `"format": "scanbooth-session"`) or, for derived outputs, a folder the
//! caller names explicitly. Symbolic links are removed, never followed.
//!
//! **Anonymize.** A new session (written by [`SessionWriter`], so atomic
//! and CRC-listed as any capture) with the same shots and depth frames
//! (bit-exact), and: no colour frames; the id replaced (default
//! `anonymous`); `created` truncated to the day; frame and event timestamps
//! rebased so the first frame is at 1 s (intervals kept exactly); camera
//! serials and device paths replaced by `camN` / empty (they identify the
//! booth). Files not listed in the manifest (ground truth, notes) are not
//! copied.

use std::collections::BTreeMap;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use super::{
    CameraEvent, FORMAT, MANIFEST_FILE, Session, SessionError, SessionStatus, SessionWriter,
    ShotFrame,
};
use crate::io::atomic::sync_dir;

/// What [`purge`] removed.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct PurgeReport {
    /// Regular files overwritten and removed.
    pub files: usize,
    /// Bytes overwritten with zeros.
    pub bytes: u64,
    /// Folders removed (including the top ones).
    pub dirs: usize,
    /// Symbolic links and other non-regular entries removed unfollowed.
    pub links: usize,
}

impl PurgeReport {
    fn add(&mut self, other: &PurgeReport) {
        self.files += other.files;
        self.bytes += other.bytes;
        self.dirs += other.dirs;
        self.links += other.links;
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> SessionError + '_ {
    move |source| SessionError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Checks that `dir` is a session folder: its manifest's `format` field is
/// [`FORMAT`]. The rest of the manifest may be damaged (a crashed capture
/// can still be purged).
pub fn check_is_session(dir: &Path) -> Result<(), SessionError> {
    let manifest = dir.join(MANIFEST_FILE);
    let bytes = match fs::read(&manifest) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(SessionError::NoManifest {
                dir: dir.to_path_buf(),
            });
        }
        Err(e) => return Err(io_err(&manifest)(e)),
    };
    let format = serde_json::from_slice::<serde_json::Value>(&bytes)
        .ok()
        .and_then(|v| v.get("format").cloned());
    match format {
        Some(serde_json::Value::String(f)) if f == FORMAT => Ok(()),
        other => Err(SessionError::WrongFormat {
            file: manifest.display().to_string(),
            found: other.map_or_else(|| "missing".into(), |v| v.to_string()),
        }),
    }
}

/// Everything [`purge`] would remove below `dir` (files and links first,
/// folders after their contents), without touching anything.
pub fn purge_plan(dir: &Path) -> Result<Vec<PathBuf>, SessionError> {
    let mut out = Vec::new();
    plan_into(dir, &mut out)?;
    Ok(out)
}

fn plan_into(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), SessionError> {
    let mut entries: Vec<PathBuf> = fs::read_dir(dir)
        .map_err(io_err(dir))?
        .map(|e| e.map(|e| e.path()))
        .collect::<Result<_, _>>()
        .map_err(io_err(dir))?;
    entries.sort();
    for p in entries {
        let meta = fs::symlink_metadata(&p).map_err(io_err(&p))?;
        if meta.is_dir() {
            plan_into(&p, out)?;
        } else {
            out.push(p);
        }
    }
    out.push(dir.to_path_buf());
    Ok(())
}

/// Overwrites `path` (a regular file) with zeros over its length and
/// fsyncs it.
fn zero_fill(path: &Path, len: u64) -> Result<(), SessionError> {
    let mut f = fs::OpenOptions::new()
        .write(true)
        .open(path)
        .map_err(io_err(path))?;
    let block = vec![0u8; 1 << 16];
    let mut left = len;
    while left > 0 {
        let n = left.min(block.len() as u64) as usize;
        f.write_all(&block[..n]).map_err(io_err(path))?;
        left -= n as u64;
    }
    f.sync_all().map_err(io_err(path))
}

/// Removes `dir` and everything below it, each regular file overwritten
/// with zeros and fsynced first (module docs). The caller decides whether
/// `dir` may be purged ([`check_is_session`] for a session).
pub fn purge_dir(dir: &Path) -> Result<PurgeReport, SessionError> {
    let meta = fs::symlink_metadata(dir).map_err(io_err(dir))?;
    if !meta.is_dir() {
        return Err(SessionError::Io {
            path: dir.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a folder"),
        });
    }
    let mut report = PurgeReport::default();
    for p in purge_plan(dir)? {
        let meta = fs::symlink_metadata(&p).map_err(io_err(&p))?;
        if meta.is_dir() {
            fs::remove_dir(&p).map_err(io_err(&p))?;
            report.dirs += 1;
        } else if meta.is_file() {
            zero_fill(&p, meta.len())?;
            fs::remove_file(&p).map_err(io_err(&p))?;
            report.files += 1;
            report.bytes += meta.len();
        } else {
            fs::remove_file(&p).map_err(io_err(&p))?;
            report.links += 1;
        }
    }
    if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
        sync_dir(parent).map_err(io_err(parent))?;
    }
    Ok(report)
}

/// Purges a session folder (it must be one, [`check_is_session`]) and the
/// output folders derived from it (`outputs`, named by the caller; each
/// must be a folder). Nothing is removed unless every check passes first.
pub fn purge(session: &Path, outputs: &[PathBuf]) -> Result<PurgeReport, SessionError> {
    check_is_session(session)?;
    for o in outputs {
        let meta = fs::symlink_metadata(o).map_err(io_err(o))?;
        if !meta.is_dir() {
            return Err(SessionError::Io {
                path: o.clone(),
                source: std::io::Error::new(
                    std::io::ErrorKind::InvalidInput,
                    "an output to purge must be a folder",
                ),
            });
        }
    }
    let mut report = purge_dir(session)?;
    for o in outputs {
        report.add(&purge_dir(o)?);
    }
    Ok(report)
}

/// How [`anonymize`] renames.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AnonymizeOptions {
    /// The new session id.
    pub id: String,
}

impl Default for AnonymizeOptions {
    fn default() -> Self {
        AnonymizeOptions {
            id: "anonymous".into(),
        }
    }
}

/// What [`anonymize`] wrote and dropped.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct AnonymizeReport {
    /// Shots copied.
    pub shots: usize,
    /// Depth frames copied (bit-exact).
    pub depth_frames: usize,
    /// Colour frames dropped.
    pub color_frames_dropped: usize,
    /// Files below the source folder not listed in its manifest (ground
    /// truth, notes, leftovers), not copied.
    pub unlisted_not_copied: usize,
}

/// The first frame's new timestamp after rebasing (ns).
pub const REBASED_START_NS: u64 = 1_000_000_000;

/// Writes an anonymised copy of the session `src` into `dst` (module docs).
/// `src` must open and verify ([`Session::open`]); `dst` must not exist or
/// be empty (missing parent folders are created).
pub fn anonymize(
    src: &Path,
    dst: &Path,
    options: &AnonymizeOptions,
) -> Result<AnonymizeReport, SessionError> {
    let session = Session::open(src)?;
    let m = session.manifest();
    let mut rig = m.rig.clone();
    for cam in &mut rig.cameras {
        cam.serial = format!("cam{}", cam.id);
        cam.device = String::new();
    }
    let first_ns = m
        .shots
        .iter()
        .flat_map(|s| s.frames.iter().map(|f| f.timestamp_ns))
        .chain(m.camera_events.iter().map(|e| e.at_ns))
        .min()
        .unwrap_or(0);
    let rebase = |t: u64| t.saturating_sub(first_ns).saturating_add(REBASED_START_NS);
    // `--out outbox/x` with no `outbox/` yet: made (the copy itself is
    // created owner-only by the writer).
    if let Some(parent) = dst.parent().filter(|p| !p.as_os_str().is_empty())
        && !parent.is_dir()
    {
        fs::create_dir_all(parent).map_err(io_err(parent))?;
    }
    let mut writer = SessionWriter::create(dst, &rig, &options.id)?;
    let day = m.created.get(..10).unwrap_or("1970-01-01");
    writer.set_created(format!("{day}T00:00:00Z"))?;
    let mut events: BTreeMap<usize, Vec<&CameraEvent>> = BTreeMap::new();
    for e in &m.camera_events {
        events.entry(e.at_shot).or_default().push(e);
    }
    let mut report = AnonymizeReport {
        shots: 0,
        depth_frames: 0,
        color_frames_dropped: 0,
        unlisted_not_copied: 0,
    };
    let mut listed: std::collections::BTreeSet<PathBuf> = m
        .shots
        .iter()
        .flat_map(|s| s.frames.iter())
        .flat_map(|f| std::iter::once(&f.file).chain(f.color.as_ref().map(|c| &c.file)))
        .map(|f| src.join(f))
        .collect();
    listed.insert(src.join(MANIFEST_FILE));
    report.unlisted_not_copied = purge_plan(src)?
        .iter()
        .filter(|p| !p.is_dir() && !listed.contains(*p))
        .count();
    for shot in &m.shots {
        for e in events.remove(&shot.index).unwrap_or_default() {
            writer.add_camera_event(CameraEvent {
                at_ns: rebase(e.at_ns),
                ..e.clone()
            })?;
        }
        let depths = shot
            .frames
            .iter()
            .map(|f| session.frame(shot.index, f.camera))
            .collect::<Result<Vec<_>, _>>()?;
        let frames: Vec<ShotFrame<'_>> = shot
            .frames
            .iter()
            .zip(&depths)
            .map(|(f, depth)| ShotFrame {
                camera: f.camera,
                depth,
                color: None,
                timestamp_ns: rebase(f.timestamp_ns),
            })
            .collect();
        writer.add_shot(&frames)?;
        report.shots += 1;
        report.depth_frames += frames.len();
        report.color_frames_dropped += shot.frames.iter().filter(|f| f.color.is_some()).count();
    }
    for e in events.into_values().flatten() {
        writer.add_camera_event(CameraEvent {
            at_ns: rebase(e.at_ns),
            ..e.clone()
        })?;
    }
    let status = match &m.status {
        SessionStatus::Recording => SessionStatus::Interrupted {
            reason: "the source session was still recording (or crashed)".into(),
        },
        other => other.clone(),
    };
    writer.finish(status)?;
    Ok(report)
}
