//! `scanbooth calib check FILE [--json]`.

use super::{CliError, print_json};
use scanbooth::inspect::{Inspection, inspect_rig};
use std::path::Path;
use std::process::ExitCode;

/// Validates a rig file; exit 0 when valid, 2 with every problem listed otherwise.
pub fn check(file: &Path, json: bool) -> Result<ExitCode, CliError> {
    let report = inspect_rig(file)?;
    if json {
        print_json(&report)?;
    } else if let Inspection::Rig {
        name,
        cameras,
        problems,
        ..
    } = &report
    {
        if problems.is_empty() {
            println!(
                "{}: rig `{name}` is valid ({} cameras)",
                file.display(),
                cameras.len()
            );
        } else {
            println!("{}: rig `{name}` is NOT valid", file.display());
            super::info::print_problems(problems);
        }
    }
    Ok(if report.problems().is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}
