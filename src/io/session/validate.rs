//! The reader's checks: every problem of a manifest and its frame files,
//! collected, each as one line naming the file or field.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Component, Path};

use rayon::prelude::*;

use super::manifest::{FrameEntry, Manifest};
use crate::calib::Rig;
use crate::io::depth_png::{decode_color_png, decode_depth_png};

/// Problems of the rig copy: every problem [`Rig::validate`] finds, its
/// field given as a path inside the manifest (`rig.cameras[1].id: …`).
pub(super) fn rig_problems(rig: &Rig) -> Vec<String> {
    rig.validate()
        .iter()
        .map(|p| format!("rig.{}: {}", p.field, p.message))
        .collect()
}

/// A relative, `/`-separated path that stays inside the session folder.
fn is_safe_relative(file: &str) -> bool {
    let path = Path::new(file);
    !file.is_empty()
        && !file.contains('\\')
        && path.components().all(|c| matches!(c, Component::Normal(_)))
}

/// Problems of the manifest itself, plus every listed file that does not
/// exist (a cheap `stat` each; no file is read).
pub(super) fn manifest_problems(dir: &Path, m: &Manifest) -> Vec<String> {
    let mut problems = rig_problems(&m.rig);
    if m.id.is_empty() {
        problems.push("id: empty".to_string());
    }
    let mut session_cams = BTreeSet::new();
    for &c in &m.cameras {
        if !session_cams.insert(c) {
            problems.push(format!("cameras: camera {c} listed twice"));
        }
        if !m.rig.cameras.iter().any(|rc| rc.id == c) {
            problems.push(format!("cameras: camera {c} is not in the rig"));
        }
    }
    let mut files = BTreeSet::new();
    // camera -> (shot index, timestamp) of its previous frame
    let mut last: BTreeMap<u16, (usize, u64)> = BTreeMap::new();
    for (s, shot) in m.shots.iter().enumerate() {
        if shot.index != s {
            problems.push(format!(
                "shots[{s}].index: {} where {s} was expected",
                shot.index
            ));
        }
        if shot.frames.is_empty() {
            problems.push(format!("shots[{s}].frames: empty"));
        }
        let mut in_shot = BTreeSet::new();
        for (f, frame) in shot.frames.iter().enumerate() {
            let at = format!("shots[{s}].frames[{f}]");
            if !session_cams.contains(&frame.camera) {
                problems.push(format!(
                    "{at}.camera: camera {} is not a session camera",
                    frame.camera
                ));
            }
            if !in_shot.insert(frame.camera) {
                problems.push(format!(
                    "{at}.camera: camera {} has two frames in shot {s}",
                    frame.camera
                ));
            }
            let mut listed = vec![frame.file.as_str()];
            listed.extend(frame.color.as_ref().map(|c| c.file.as_str()));
            for file in listed {
                if !is_safe_relative(file) {
                    problems.push(format!(
                        "{at}: file `{file}` is not a relative path inside the session"
                    ));
                } else if !files.insert(file.to_string()) {
                    problems.push(format!("{file}: listed more than once"));
                } else if !dir.join(file).is_file() {
                    problems.push(format!(
                        "{file}: listed in shots[{s}] (camera {}) but missing",
                        frame.camera
                    ));
                }
            }
            if let Some(&(prev_shot, prev_ns)) = last.get(&frame.camera)
                && frame.timestamp_ns <= prev_ns
            {
                problems.push(format!(
                    "camera {}: shots[{s}] timestamp_ns {} is not after shots[{prev_shot}] ({prev_ns})",
                    frame.camera, frame.timestamp_ns
                ));
            }
            last.insert(frame.camera, (s, frame.timestamp_ns));
        }
        let missing: Vec<u16> = session_cams
            .iter()
            .copied()
            .filter(|c| !in_shot.contains(c))
            .collect();
        if shot.missing != missing {
            problems.push(format!(
                "shots[{s}].missing: {:?} but the frames lack cameras {missing:?}",
                shot.missing
            ));
        }
        if shot.complete != missing.is_empty() {
            problems.push(format!(
                "shots[{s}].complete: {} but {} camera(s) lack a frame",
                shot.complete,
                missing.len()
            ));
        }
    }
    for (e, event) in m.camera_events.iter().enumerate() {
        if !session_cams.contains(&event.camera) {
            problems.push(format!(
                "camera_events[{e}].camera: camera {} is not a session camera",
                event.camera
            ));
        }
        if event.at_shot > m.shots.len() {
            problems.push(format!(
                "camera_events[{e}].at_shot: {} beyond the {} shots",
                event.at_shot,
                m.shots.len()
            ));
        }
    }
    problems
}

/// Reads, checksums and decodes every listed frame that exists and checks
/// its size against its camera (in parallel; problems in manifest order).
pub(super) fn frame_problems(dir: &Path, m: &Manifest) -> Vec<String> {
    let frames: Vec<&FrameEntry> = m.shots.iter().flat_map(|s| s.frames.iter()).collect();
    let per_frame: Vec<Vec<String>> = frames
        .par_iter()
        .map(|f| one_frame_problems(dir, m, f))
        .collect();
    per_frame.into_iter().flatten().collect()
}

fn one_frame_problems(dir: &Path, m: &Manifest, frame: &FrameEntry) -> Vec<String> {
    let mut problems = Vec::new();
    let Some(bytes) = read_listed(dir, &frame.file, &mut problems) else {
        return problems;
    };
    check_crc(&frame.file, &bytes, frame.crc32, &mut problems);
    match decode_depth_png(&bytes, &frame.file) {
        Err(e) => problems.push(e.to_string()),
        Ok(img) => {
            if let Some(cam) = m.rig.cameras.iter().find(|c| c.id == frame.camera)
                && (img.width, img.height) != (cam.width, cam.height)
            {
                problems.push(format!(
                    "{}: size {}x{} differs from camera {} ({}x{})",
                    frame.file, img.width, img.height, cam.id, cam.width, cam.height
                ));
            }
        }
    }
    if let Some(color) = &frame.color
        && let Some(bytes) = read_listed(dir, &color.file, &mut problems)
    {
        check_crc(&color.file, &bytes, color.crc32, &mut problems);
        if let Err(e) = decode_color_png(&bytes, &color.file) {
            problems.push(e.to_string());
        }
    }
    problems
}

/// The bytes of a listed file. `None` for an unsafe path or a missing file
/// (both already reported by [`manifest_problems`]) and for an unreadable
/// one (reported here).
fn read_listed(dir: &Path, file: &str, problems: &mut Vec<String>) -> Option<Vec<u8>> {
    if !is_safe_relative(file) {
        return None;
    }
    match std::fs::read(dir.join(file)) {
        Ok(bytes) => Some(bytes),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => {
            problems.push(format!("{file}: cannot be read: {e}"));
            None
        }
    }
}

fn check_crc(file: &str, bytes: &[u8], expected: u32, problems: &mut Vec<String>) {
    let found = crc32fast::hash(bytes);
    if found != expected {
        problems.push(format!(
            "{file}: crc32 {found:08x} differs from the manifest's {expected:08x}"
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn safe_paths() {
        assert!(is_safe_relative("cam0/000000.depth.png"));
        assert!(!is_safe_relative("../x.png"));
        assert!(!is_safe_relative("/etc/passwd"));
        assert!(!is_safe_relative("cam0/../../x"));
        assert!(!is_safe_relative(""));
        assert!(!is_safe_relative("./cam0/x"));
    }
}
