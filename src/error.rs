//! What kind of failure an error is, so the binary can choose its exit code.
//!
//! Every module has its own error enum (thiserror). Each implements
//! [`Classify`], which says whether the failure was caused by the input the
//! user gave (a malformed file, a calibration that is not rigid: exit code 2)
//! or happened while running (a disk that fails, a device that vanishes: exit
//! code 1).

/// The class of an error, deciding the binary's exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorClass {
    /// The input (a file, a flag value, a calibration) is wrong: exit code 2.
    BadInput,
    /// Something failed while running (I/O, a device): exit code 1.
    Runtime,
}

/// Implemented by every module error.
pub trait Classify {
    /// Whether this error is the input's fault or the run's.
    fn class(&self) -> ErrorClass;
}

/// Classifies an I/O error: a missing or unreadable file the user named is bad
/// input; anything else (disk full, interrupted) is a runtime failure.
pub fn classify_io(err: &std::io::Error) -> ErrorClass {
    use std::io::ErrorKind::*;
    match err.kind() {
        NotFound | PermissionDenied | InvalidData | InvalidInput | UnexpectedEof | IsADirectory
        | NotADirectory => ErrorClass::BadInput,
        _ => ErrorClass::Runtime,
    }
}
