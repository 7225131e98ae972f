//! `scanbooth completions SHELL` and `scanbooth man [--out DIR]`: the shell
//! completion script and the manual pages, generated from this binary's own
//! clap definitions (clap_complete, clap_mangen), so they name exactly the
//! commands and options that exist.

use super::{Cli, CliError};
use clap::CommandFactory;
use scanbooth::ErrorClass;
use scanbooth::io::atomic::write_atomic;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

fn runtime(e: impl Into<anyhow::Error>) -> CliError {
    CliError {
        error: e.into(),
        class: ErrorClass::Runtime,
    }
}

fn to_stdout(bytes: &[u8]) -> Result<ExitCode, CliError> {
    let mut out = std::io::stdout().lock();
    out.write_all(bytes)
        .and_then(|()| out.flush())
        .map_err(|e| runtime(anyhow::anyhow!("writing to stdout: {e}")))?;
    Ok(ExitCode::SUCCESS)
}

/// Prints the completion script for `shell` on stdout.
pub fn completions(shell: clap_complete::Shell) -> Result<ExitCode, CliError> {
    let mut command = Cli::command();
    let mut script = Vec::new();
    clap_complete::generate(shell, &mut command, "scanbooth", &mut script);
    to_stdout(&script)
}

/// Without `out`: prints the manual page `scanbooth(1)` (every command with
/// its one-line description) on stdout. With `out`: writes it and one page
/// per command (`scanbooth-capture.1`, `scanbooth-calib-list.1`, …, every
/// option described) into that folder, atomically, and lists them.
pub fn man(out: Option<&Path>) -> Result<ExitCode, CliError> {
    let mut command = Cli::command().disable_help_subcommand(true);
    // Names every subcommand's page (`scanbooth-calib-list`) and usage.
    command.build();
    let Some(dir) = out else {
        return to_stdout(&render(&clap_mangen::Man::new(command))?);
    };
    if !dir.is_dir() {
        return Err(CliError {
            error: anyhow::anyhow!("--out {}: not a folder", dir.display()),
            class: ErrorClass::BadInput,
        });
    }
    let mut pages = Vec::new();
    collect_pages(&command, &mut pages);
    for page in &pages {
        let path: PathBuf = dir.join(page.get_filename());
        write_atomic(&path, &render(page)?)
            .map_err(|e| runtime(anyhow::anyhow!("{}: {e}", path.display())))?;
        println!("wrote {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// The page of `command` and of every subcommand below it, parents first.
fn collect_pages(command: &clap::Command, pages: &mut Vec<clap_mangen::Man>) {
    pages.push(clap_mangen::Man::new(command.clone()));
    for sub in command.get_subcommands() {
        collect_pages(sub, pages);
    }
}

fn render(page: &clap_mangen::Man) -> Result<Vec<u8>, CliError> {
    let mut bytes = Vec::new();
    page.render(&mut bytes).map_err(runtime)?;
    Ok(bytes)
}
