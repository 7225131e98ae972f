//! The `scanbooth` binary: parses the command line, calls the library, prints.
//! No algorithm lives here (see `src/cli/`).
//!
//! Exit codes: 0 success, 1 failure while running, 2 bad usage or bad input.

use std::process::ExitCode;

mod cli;

fn main() -> ExitCode {
    let args = match cli::parse() {
        Ok(args) => args,
        Err(e) => {
            // clap prints usage errors and --help/--version itself.
            let _ = e.print();
            return ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(2));
        }
    };
    match cli::run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", error_text(&e.error));
            ExitCode::from(e.exit_code())
        }
    }
}

/// The error and its causes, `a: b: c`, skipping a cause whose text the
/// message already contains (most of ours print their source themselves).
fn error_text(error: &anyhow::Error) -> String {
    let mut text = error.to_string();
    for cause in error.chain().skip(1) {
        let c = cause.to_string();
        if !text.contains(&c) {
            text.push_str(": ");
            text.push_str(&c);
        }
    }
    text
}
