//! `cargo xtask`: long jobs kept out of the test suite.
//!
//! * `cargo xtask validate vdptag [...]`: planner validation against published VDPTag2 numbers
//!   (module [`validate`]).
//! * `cargo xtask experiment paper|vdptrack|sda [--quick]`: the paper's experiments; `figures`,
//!   the panels of its Figures 2 and 3; `planners`, the planner head-to-head; `tree-particles`,
//!   the in-tree particle budget study (module [`experiment`]); `calibration`, the calibration
//!   study of VDPTrack's hypothesis belief (module [`calibration`]).

mod calibration;
mod common;
mod experiment;
mod validate;

use clap::Parser;
use std::process::ExitCode;

/// The command line of `cargo xtask`.
#[derive(Debug, Parser)]
#[command(
    name = "cargo xtask",
    about = "Long jobs of mdh, kept out of the test suite"
)]
enum Xtask {
    /// Planner validation against published numbers.
    #[command(subcommand)]
    Validate(validate::Validate),
    /// The paper's experiments, their figures and the studies of docs/experiments/.
    #[command(subcommand)]
    Experiment(experiment::Experiment),
}

fn main() -> ExitCode {
    let result = match Xtask::parse() {
        Xtask::Validate(v) => validate::main(v),
        // A bad MDH_SIMD (an environment setting) is reported as itself, before any config.
        Xtask::Experiment(e) => mdh_core::Vectorizer::from_env()
            .map_err(|e| e.to_string())
            .and_then(|_| experiment::main(e)),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: {e}");
            ExitCode::FAILURE
        }
    }
}
