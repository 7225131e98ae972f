//! The small helpers every output of a replay shares: creating the output
//! folder (private, 0700), writing a file atomically, and a stage's time in
//! milliseconds.

use std::path::Path;
use std::time::Instant;

use super::error::ReplayError;
use crate::io::atomic::{create_private_dir, write_atomic};

pub(super) fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

pub(super) fn ensure_out(out: &Path) -> Result<(), ReplayError> {
    if out.is_dir() {
        return Ok(());
    }
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty())
        && !parent.is_dir()
    {
        std::fs::create_dir_all(parent).map_err(|source| ReplayError::Io {
            path: parent.to_path_buf(),
            source,
        })?;
    }
    create_private_dir(out).map_err(|source| ReplayError::Io {
        path: out.to_path_buf(),
        source,
    })
}

pub(super) fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ReplayError> {
    write_atomic(path, bytes).map_err(|source| ReplayError::Io {
        path: path.to_path_buf(),
        source,
    })
}
