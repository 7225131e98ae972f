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
            eprintln!("error: {:#}", e.error);
            ExitCode::from(e.exit_code())
        }
    }
}
