//! The `mdh` command line for the biased-sensor problem: `biased-sensor run CONFIG`, `check`,
//! `merge`, `report`.

fn main() -> std::process::ExitCode {
    mdh_experiment::cli::main_with(
        mdh_experiment::Registry::new().with(biased_sensor::BiasedSensorProblem),
    )
}
