//! `scanbooth rig check`: the daily rig health check (docs/rig-check.md),
//! on a recording of the empty booth or (feature `live`) on the rig's live
//! cameras; both go through `health::check_rig`.

use super::{CliError, print_json};
use scanbooth::acquire::{FrameSource, Pacing, ReplaySource};
use scanbooth::calib::Rig;
use scanbooth::calib::builtin::resolve_rig;
use scanbooth::health::{RigCheckOptions, Verdict, check_rig};
use std::path::Path;
use std::process::ExitCode;

/// Runs the check. The rig is `--rig` (a built-in name or a rig file), else
/// the one recorded in the session (live cameras: the built-in `booth6`). Exit 0 when no camera
/// fails, 1 when one does; a bad rig or session is an error (exit 2).
pub fn check(
    rig: Option<&Path>,
    session: Option<&Path>,
    fps: f64,
    seed: u64,
    json: bool,
) -> Result<ExitCode, CliError> {
    let options = RigCheckOptions {
        expected_fps: fps,
        seed,
        ..RigCheckOptions::default()
    };
    let (rig, source): (Rig, Box<dyn FrameSource>) = match session {
        Some(dir) => {
            let replay = ReplaySource::open(dir, Pacing::AsFastAsPossible)?;
            let rig = match rig {
                Some(spec) => resolve_rig(spec)?,
                None => replay.session().manifest().rig.clone(),
            };
            (rig, Box::new(replay))
        }
        None => live(rig)?,
    };
    let report = check_rig(&rig, source, &options)?;
    if json {
        print_json(&report)?;
    } else {
        println!("{report}");
    }
    Ok(if report.verdict == Verdict::Fail {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

#[cfg(not(feature = "live"))]
fn live(_rig: Option<&Path>) -> Result<(Rig, Box<dyn FrameSource>), CliError> {
    // clap requires --session without the `live` feature.
    Err(CliError {
        error: anyhow::anyhow!(
            "rig check: give --session EMPTY_SESSION (live cameras need the `live` feature)"
        ),
        class: scanbooth::ErrorClass::BadInput,
    })
}

#[cfg(feature = "live")]
fn live(rig: Option<&Path>) -> Result<(Rig, Box<dyn FrameSource>), CliError> {
    use scanbooth::calib::builtin::DEFAULT_RIG;
    let rig = resolve_rig(rig.unwrap_or(Path::new(DEFAULT_RIG)))?;
    let source = live_cameras::LiveCameras::new(&rig)?;
    Ok((rig, Box::new(source)))
}

#[cfg(feature = "live")]
mod live_cameras {
    //! The rig's live cameras, each opened on its own: a camera that cannot
    //! be opened becomes a stream whose first poll reports why, so the check
    //! reports it as not streaming and still checks the others.

    use scanbooth::acquire::live::device::LiveStream;
    use scanbooth::acquire::{AcquireError, CameraStream, FrameSource, Poll};
    use scanbooth::calib::{Camera, Rig};
    use std::time::Duration;

    pub struct LiveCameras {
        cameras: Vec<Camera>,
    }

    impl LiveCameras {
        pub fn new(rig: &Rig) -> Result<LiveCameras, AcquireError> {
            let mut cameras = rig.cameras.clone();
            cameras.sort_by_key(|c| c.id);
            Ok(LiveCameras { cameras })
        }
    }

    struct Unopened {
        camera: u16,
        error: Option<AcquireError>,
    }

    impl CameraStream for Unopened {
        fn camera(&self) -> u16 {
            self.camera
        }

        fn poll(&mut self, _wait: Duration) -> Result<Poll, AcquireError> {
            match self.error.take() {
                Some(e) => Err(e),
                None => Ok(Poll::End),
            }
        }
    }

    impl FrameSource for LiveCameras {
        fn describe(&self) -> String {
            format!("live ({} V4L2 cameras)", self.cameras.len())
        }

        fn into_streams(self: Box<Self>) -> Result<Vec<Box<dyn CameraStream>>, AcquireError> {
            Ok(self
                .cameras
                .iter()
                .map(|c| match LiveStream::open(c) {
                    Ok(s) => Box::new(s) as Box<dyn CameraStream>,
                    Err(e) => Box::new(Unopened {
                        camera: c.id,
                        error: Some(e),
                    }),
                })
                .collect())
        }
    }
}
