//! [`SessionWriter`]: frames first, manifest last, every file atomic.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::manifest::{
    CameraEvent, ColorEntry, FORMAT, FORMAT_VERSION, FrameEntry, FrameKind, MANIFEST_FILE,
    Manifest, SessionStatus, Shot, camera_dir, color_file, depth_file,
};
use super::validate::rig_problems;
use super::{SessionError, time};
use crate::calib::Rig;
use crate::io::atomic::{RealStorage, Storage};
use crate::io::depth_png::{ColorImage, DepthImage, encode_color_png, encode_depth_png};
use rayon::prelude::*;

/// One camera's frame handed to [`SessionWriter::add_shot`].
#[derive(Debug, Clone, Copy)]
pub struct ShotFrame<'a> {
    /// Camera id (must be in the rig).
    pub camera: u16,
    /// The depth frame; its size must equal the camera's `width × height`.
    pub depth: &'a DepthImage,
    /// Optional 8-bit RGB colour frame.
    pub color: Option<&'a ColorImage>,
    /// Capture time (ns); must be later than this camera's previous frame.
    pub timestamp_ns: u64,
}

/// Writes a session folder. A shot is acknowledged (`add_shot` returns
/// `Ok`) only after its frames and then the manifest listing it are durable.
pub struct SessionWriter {
    dir: PathBuf,
    manifest: Manifest,
    storage: Box<dyn Storage>,
    /// Last acknowledged timestamp per camera (ns).
    last_ns: BTreeMap<u16, u64>,
    poisoned: bool,
}

impl std::fmt::Debug for SessionWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SessionWriter")
            .field("dir", &self.dir)
            .field("shots", &self.manifest.shots.len())
            .field("poisoned", &self.poisoned)
            .finish()
    }
}

impl SessionWriter {
    /// Creates the session folder `dir` (0700; it must not exist or be
    /// empty), a `camN` folder per rig camera, and the first manifest
    /// (status `recording`, no shots). Every rig camera is a session camera.
    pub fn create(dir: &Path, rig: &Rig, id: &str) -> Result<SessionWriter, SessionError> {
        SessionWriter::create_with_storage(dir, rig, id, Box::new(RealStorage))
    }

    /// As [`SessionWriter::create`], writing through `storage` (a test
    /// double can fail or slow down writes).
    pub fn create_with_storage(
        dir: &Path,
        rig: &Rig,
        id: &str,
        storage: Box<dyn Storage>,
    ) -> Result<SessionWriter, SessionError> {
        let problems = rig_problems(rig);
        if !problems.is_empty() {
            return Err(SessionError::InvalidRig { problems });
        }
        storage.create_dir(dir).map_err(|source| {
            if source.kind() == std::io::ErrorKind::AlreadyExists {
                SessionError::AlreadyExists {
                    dir: dir.to_path_buf(),
                }
            } else {
                SessionError::Io {
                    path: dir.to_path_buf(),
                    source,
                }
            }
        })?;
        let mut cameras: Vec<u16> = rig.cameras.iter().map(|c| c.id).collect();
        cameras.sort_unstable();
        for &camera in &cameras {
            let sub = dir.join(camera_dir(camera));
            storage
                .create_dir(&sub)
                .map_err(|source| SessionError::Io { path: sub, source })?;
        }
        let manifest = Manifest {
            format: FORMAT.to_string(),
            format_version: FORMAT_VERSION,
            id: id.to_string(),
            created: time::now_rfc3339_utc(),
            software_version: env!("CARGO_PKG_VERSION").to_string(),
            status: SessionStatus::Recording,
            rig: rig.clone(),
            cameras,
            shots: Vec::new(),
            camera_events: Vec::new(),
        };
        let mut writer = SessionWriter {
            dir: dir.to_path_buf(),
            manifest,
            storage,
            last_ns: BTreeMap::new(),
            poisoned: false,
        };
        let first = writer.manifest.clone();
        writer.commit(first)?;
        Ok(writer)
    }

    /// Replaces the manifest's `created` time (RFC 3339 UTC) and rewrites
    /// the manifest (an anonymised copy keeps only the day).
    pub(crate) fn set_created(&mut self, created: String) -> Result<(), SessionError> {
        if self.poisoned {
            return Err(SessionError::Poisoned {
                dir: self.dir.clone(),
            });
        }
        let mut next = self.manifest.clone();
        next.created = created;
        self.commit(next)
    }

    /// The session folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The manifest as last written to disk.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Writes one shot: checks every frame (camera in the rig, no camera
    /// twice, size equals the camera's, timestamp later than the camera's
    /// previous one) before writing anything, then writes each frame file
    /// atomically (the frames of a shot in parallel), then the manifest
    /// listing the shot. Returns the shot's index once all of it is durable.
    ///
    /// If a frame write fails, the manifest on disk is the previous one and
    /// the writer can go on (the frames written so far are unlisted
    /// leftovers, overwritten by the next shot). If the manifest write fails
    /// the writer is poisoned ([`SessionError::Poisoned`] from then on).
    pub fn add_shot(&mut self, frames: &[ShotFrame<'_>]) -> Result<usize, SessionError> {
        self.add_shots(&[frames]).map(|range| range.start)
    }

    /// Group commit: writes several shots' frames (all in parallel), then
    /// one manifest listing all of them, and returns their index range once
    /// everything is durable. Every frame of every shot is checked first
    /// (timestamps also across the shots of the batch), so a bad frame
    /// writes nothing. Failure semantics as [`SessionWriter::add_shot`]: on a
    /// frame-write error no shot of the batch is acknowledged.
    ///
    /// One manifest write per batch instead of per shot is what lets
    /// persistence keep up with a 30 fps rig on a disk whose fsync costs
    /// several milliseconds (docs/pipeline.md, "Persistence rate").
    pub fn add_shots(
        &mut self,
        shots: &[&[ShotFrame<'_>]],
    ) -> Result<std::ops::Range<usize>, SessionError> {
        if self.poisoned {
            return Err(SessionError::Poisoned {
                dir: self.dir.clone(),
            });
        }
        let first = self.manifest.shots.len();
        let mut sorted_shots: Vec<Vec<&ShotFrame<'_>>> = Vec::with_capacity(shots.len());
        let saved_last = self.last_ns.clone();
        for (k, frames) in shots.iter().enumerate() {
            let mut sorted: Vec<&ShotFrame<'_>> = frames.iter().collect();
            sorted.sort_by_key(|f| f.camera);
            if let Err(e) = self.check_shot(first + k, &sorted) {
                self.last_ns = saved_last;
                return Err(e);
            }
            // Later shots of the batch are checked against this one.
            for frame in &sorted {
                self.last_ns.insert(frame.camera, frame.timestamp_ns);
            }
            sorted_shots.push(sorted);
        }
        self.last_ns = saved_last;

        let jobs: Vec<(usize, &ShotFrame<'_>)> = sorted_shots
            .iter()
            .enumerate()
            .flat_map(|(k, sorted)| sorted.iter().map(move |f| (first + k, *f)))
            .collect();
        let written: Result<Vec<FrameEntry>, SessionError> = jobs
            .par_iter()
            .map(|&(index, frame)| self.write_frame(index, frame))
            .collect();
        let mut entries = written?.into_iter();

        let mut next = self.manifest.clone();
        for (k, sorted) in sorted_shots.iter().enumerate() {
            let frames: Vec<FrameEntry> = entries.by_ref().take(sorted.len()).collect();
            let missing: Vec<u16> = self
                .manifest
                .cameras
                .iter()
                .copied()
                .filter(|c| !frames.iter().any(|e| e.camera == *c))
                .collect();
            next.shots.push(Shot {
                index: first + k,
                frames,
                complete: missing.is_empty(),
                missing,
            });
        }
        self.commit(next)?;
        for sorted in &sorted_shots {
            for frame in sorted {
                self.last_ns.insert(frame.camera, frame.timestamp_ns);
            }
        }
        Ok(first..first + sorted_shots.len())
    }

    /// Encodes and atomically writes one frame (and its colour frame).
    fn write_frame(&self, index: usize, frame: &ShotFrame<'_>) -> Result<FrameEntry, SessionError> {
        let file = depth_file(frame.camera, index);
        let bytes = encode_depth_png(frame.depth)?;
        let crc32 = crc32fast::hash(&bytes);
        self.write(&file, &bytes)?;
        let color = match frame.color {
            Some(img) => {
                let cfile = color_file(frame.camera, index);
                let cbytes = encode_color_png(img)?;
                self.write(&cfile, &cbytes)?;
                Some(ColorEntry {
                    file: cfile,
                    crc32: crc32fast::hash(&cbytes),
                })
            }
            None => None,
        };
        Ok(FrameEntry {
            camera: frame.camera,
            kind: FrameKind::DepthPng,
            file,
            crc32,
            color,
            timestamp_ns: frame.timestamp_ns,
        })
    }

    /// Records a camera event and rewrites the manifest.
    pub fn add_camera_event(&mut self, event: CameraEvent) -> Result<(), SessionError> {
        if self.poisoned {
            return Err(SessionError::Poisoned {
                dir: self.dir.clone(),
            });
        }
        if !self.manifest.cameras.contains(&event.camera) {
            return Err(SessionError::BadShot {
                shot: self.manifest.shots.len(),
                problem: format!(
                    "camera event for camera {}, which is not in the rig",
                    event.camera
                ),
            });
        }
        let mut next = self.manifest.clone();
        next.camera_events.push(event);
        self.commit(next)
    }

    /// Writes the final manifest with `status` and returns it.
    pub fn finish(mut self, status: SessionStatus) -> Result<Manifest, SessionError> {
        if self.poisoned {
            return Err(SessionError::Poisoned {
                dir: self.dir.clone(),
            });
        }
        let mut next = self.manifest.clone();
        next.status = status;
        self.commit(next)?;
        Ok(self.manifest)
    }

    fn check_shot(&self, index: usize, frames: &[&ShotFrame<'_>]) -> Result<(), SessionError> {
        let bad = |problem: String| {
            Err(SessionError::BadShot {
                shot: index,
                problem,
            })
        };
        if frames.is_empty() {
            return bad("no frames".to_string());
        }
        for (i, frame) in frames.iter().enumerate() {
            let Some(camera) = self
                .manifest
                .rig
                .cameras
                .iter()
                .find(|c| c.id == frame.camera)
            else {
                return bad(format!("camera {} is not in the rig", frame.camera));
            };
            if i > 0 && frames[i - 1].camera == frame.camera {
                return bad(format!("camera {} appears twice", frame.camera));
            }
            let (w, h) = (frame.depth.width, frame.depth.height);
            if (w, h) != (camera.width, camera.height) {
                return bad(format!(
                    "camera {}: depth frame size {w}x{h} differs from the camera's {}x{}",
                    camera.id, camera.width, camera.height
                ));
            }
            if let Some(&last) = self.last_ns.get(&frame.camera)
                && frame.timestamp_ns <= last
            {
                return bad(format!(
                    "camera {}: timestamp_ns {} is not after its previous frame's {last}",
                    camera.id, frame.timestamp_ns
                ));
            }
        }
        Ok(())
    }

    fn write(&self, rel: &str, bytes: &[u8]) -> Result<(), SessionError> {
        let path = self.dir.join(rel);
        self.storage
            .write_atomic(&path, bytes)
            .map_err(|source| SessionError::Io { path, source })
    }

    /// Writes `next` as the manifest; on success it becomes the current one,
    /// on failure the writer is poisoned (the rename may or may not have
    /// happened).
    fn commit(&mut self, next: Manifest) -> Result<(), SessionError> {
        let bytes = serde_json::to_vec_pretty(&next).map_err(|e| SessionError::Serialize {
            message: e.to_string(),
        })?;
        if let Err(e) = self.write(MANIFEST_FILE, &bytes) {
            self.poisoned = true;
            return Err(e);
        }
        self.manifest = next;
        Ok(())
    }
}
