//! `scanbooth session purge|anonymize`: a customer's data on request.

use super::{CliError, print_json};
use clap::Subcommand;
use scanbooth::io::session::privacy::{self, AnonymizeOptions};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, Subcommand)]
pub enum SessionCommand {
    /// Remove a customer's session (every file overwritten with zeros and
    /// fsynced, then unlinked) and the output folders derived from it.
    /// Without --yes, lists what would be removed and removes nothing.
    Purge {
        /// The session folder (its session.json must say scanbooth-session).
        session: PathBuf,
        /// An output folder derived from the session (replay/fit output), repeatable.
        #[arg(long = "outputs")]
        outputs: Vec<PathBuf>,
        /// Really remove.
        #[arg(long)]
        yes: bool,
        /// Print the report as JSON on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Copy a session for sharing: depth frames bit-exact, no colour frames,
    /// id replaced, date only, timestamps rebased, camera serials removed.
    Anonymize {
        /// The session folder (must verify).
        session: PathBuf,
        /// The anonymised copy (created; must not exist or be empty).
        #[arg(long)]
        out: PathBuf,
        /// The copy's session id.
        #[arg(long, default_value = "anonymous")]
        id: String,
        /// Print the report as JSON on stdout.
        #[arg(long)]
        json: bool,
    },
}

/// Runs a `session` subcommand.
pub fn run(command: SessionCommand) -> Result<ExitCode, CliError> {
    match command {
        SessionCommand::Purge {
            session,
            outputs,
            yes,
            json,
        } => purge(&session, &outputs, yes, json),
        SessionCommand::Anonymize {
            session,
            out,
            id,
            json,
        } => {
            let report = privacy::anonymize(&session, &out, &AnonymizeOptions { id })?;
            if json {
                print_json(&report)?;
            } else {
                println!(
                    "{}: anonymised copy of {}: {} shots, {} depth frames; dropped {} colour frames, {} unlisted files",
                    out.display(),
                    session.display(),
                    report.shots,
                    report.depth_frames,
                    report.color_frames_dropped,
                    report.unlisted_not_copied
                );
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn purge(session: &Path, outputs: &[PathBuf], yes: bool, json: bool) -> Result<ExitCode, CliError> {
    privacy::check_is_session(session)?;
    if !yes {
        let mut plan = privacy::purge_plan(session)?;
        for o in outputs {
            plan.extend(privacy::purge_plan(o)?);
        }
        if json {
            print_json(&serde_json::json!({
                "removed": false,
                "would_remove": plan.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
            }))?;
        } else {
            for p in &plan {
                println!("would remove {}", p.display());
            }
            println!(
                "nothing removed: pass --yes to purge these {} entries",
                plan.len()
            );
        }
        return Ok(ExitCode::SUCCESS);
    }
    let report = privacy::purge(session, outputs)?;
    if json {
        print_json(&report)?;
    } else {
        println!(
            "purged {}: {} files ({} bytes overwritten), {} folders, {} links",
            session.display(),
            report.files,
            report.bytes,
            report.dirs,
            report.links
        );
    }
    Ok(ExitCode::SUCCESS)
}
