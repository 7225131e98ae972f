//! Regenerates the shipped rig files from the built-in rigs
//! (`scanbooth::calib::builtin`: booth6 and ring6 with their low-resolution
//! variants):
//!
//! ```text
//! cargo run --example make_rigs -- calib/
//! ```
//!
//! writes `calib/booth6.json`, `calib/booth6-320x240.json`,
//! `calib/booth6-160x120.json`, `calib/ring6.json`, `calib/ring6-320x288.json`
//! and `calib/ring6-160x144.json` (atomically). The test
//! `shipped_rig_files_equal_generator` in `tests/calib.rs` fails if the
//! committed files and the generator drift apart.

use scanbooth::calib::builtin::shipped_rigs;
use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let mut args = std::env::args_os().skip(1);
    let (Some(dir), None) = (args.next(), args.next()) else {
        eprintln!("usage: cargo run --example make_rigs -- OUTPUT_DIR   (normally calib/)");
        return ExitCode::from(2);
    };
    let dir = PathBuf::from(dir);
    if !dir.is_dir() {
        eprintln!("{} is not a folder", dir.display());
        return ExitCode::from(2);
    }
    for (name, rig) in shipped_rigs() {
        let path = dir.join(&name);
        if let Err(e) = rig.save(&path) {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
        println!("wrote {} ({} cameras)", path.display(), rig.cameras.len());
    }
    ExitCode::SUCCESS
}
