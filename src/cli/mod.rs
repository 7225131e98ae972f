//! Command-line interface: clap structs and dispatch. Each subcommand lives in
//! its own file and only parses, calls the library and prints.

use clap::{Parser, Subcommand};
use scanbooth::ErrorClass;
use scanbooth::error::Classify;
use std::path::PathBuf;
use std::process::ExitCode;

mod calib;
mod info;

/// scanbooth: capture, merge and body-model fitting for an RGB-D scanning booth.
#[derive(Debug, Parser)]
#[command(name = "scanbooth", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Show what a session folder, PLY, OBJ, depth PNG or rig file holds, and every problem found.
    Info {
        /// Session folder, .ply, .obj, .png (16-bit depth) or rig .json.
        path: PathBuf,
        /// Machine-readable JSON on stdout instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Rig calibration tools.
    Calib {
        #[command(subcommand)]
        command: CalibCommand,
    },
}

#[derive(Debug, Subcommand)]
enum CalibCommand {
    /// Validate a rig file: every problem, naming camera and field.
    Check {
        /// The rig file (JSON).
        file: PathBuf,
        /// Machine-readable JSON on stdout instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// A failed command: the error to print and its class (the exit code).
pub struct CliError {
    pub error: anyhow::Error,
    pub class: ErrorClass,
}

impl CliError {
    /// 2 for bad input, 1 for a failure while running.
    pub fn exit_code(&self) -> u8 {
        match self.class {
            ErrorClass::BadInput => 2,
            ErrorClass::Runtime => 1,
        }
    }
}

impl<E: Classify + std::error::Error + Send + Sync + 'static> From<E> for CliError {
    fn from(e: E) -> Self {
        CliError {
            class: e.class(),
            error: anyhow::Error::new(e),
        }
    }
}

/// Parses `std::env::args`.
pub fn parse() -> Result<Cli, clap::Error> {
    Cli::try_parse()
}

/// Runs a parsed command. `Ok` carries the exit code (a report with
/// validation problems prints fully and still exits 2).
pub fn run(cli: Cli) -> Result<ExitCode, CliError> {
    match cli.command {
        Command::Info { path, json } => info::run(&path, json),
        Command::Calib {
            command: CalibCommand::Check { file, json },
        } => calib::check(&file, json),
    }
}

/// Prints a serialisable value as pretty JSON on stdout.
fn print_json<T: serde::Serialize>(value: &T) -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| CliError {
        error: e.into(),
        class: ErrorClass::Runtime,
    })?;
    println!("{text}");
    Ok(())
}
