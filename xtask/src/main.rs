//! `cargo xtask`: long jobs kept out of the test suite.
//!
//! * `cargo xtask validate vdptag [...]`: planner validation against published VDPTag2 numbers
//!   (module [`validate`]).
//! * `cargo xtask experiment paper|vdptrack|sda [--quick]`: the paper's experiments; `figures`,
//!   the panels of its Figures 2 and 3; `planners`, the planner head-to-head; `tree-particles`,
//!   the in-tree particle budget study (module [`experiment`]); `calibration`, the calibration
//!   study of VDPTrack's hypothesis belief (module [`calibration`]).

mod calibration;
mod experiment;
mod validate;

use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("validate") => validate::main(&args[1..]),
        // A bad MDH_SIMD (an environment setting) is reported as itself, before any config.
        Some("experiment") => mdh_core::Vectorizer::from_env()
            .map_err(|e| e.to_string())
            .and_then(|_| experiment::main(&args[1..])),
        _ => Err("usage: cargo xtask <validate|experiment> ...".to_string()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: {e}");
            ExitCode::FAILURE
        }
    }
}
