//! The `mdh` command line: runs an experiment from a JSON config (`mdh run`), merges the shard
//! files of a cluster run (`mdh merge`), and rebuilds tables and plots from `runs.jsonl`
//! (`mdh report`, optionally beside the paper's Table 1).

use clap::{Parser, Subcommand};
use mdh_sim::{Outcome, RunOptions, Shard, SimError, Spec};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "mdh",
    version,
    about = "Hypothesis-driven planning experiments (MDH-BMDP)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run an experiment config; writes config.json, runs.jsonl, summary.csv/.md and plots.
    Run {
        /// The JSON config file.
        config: PathBuf,
        /// Worker threads (0 = one per core).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Run only share I of N of the (sweep point, run) units, into runs-shard-I-of-N.jsonl.
        #[arg(long)]
        shard: Option<String>,
        /// Skip finished runs in the output folder (a torn last line is redone). This is the
        /// default: seeds fix every run, so finished runs of the same config never need redoing.
        #[arg(long, conflicts_with = "fresh")]
        resume: bool,
        /// Delete this shard's runs file in the output folder first and run everything again.
        #[arg(long)]
        fresh: bool,
        /// Output folder (overrides the config's `output`).
        #[arg(long)]
        output: Option<PathBuf>,
        /// Runs per sweep point (overrides the config's `runs`; a folder can be grown later).
        #[arg(long)]
        runs: Option<usize>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Also print the comparison with the paper's Table 1.
        #[arg(long, value_name = "paper")]
        compare: Option<String>,
    },
    /// Check a config without running it.
    Check {
        /// The JSON config file.
        config: PathBuf,
    },
    /// Merge the shard files of an output folder: check completeness, drop duplicates, summarise.
    Merge {
        /// The output folder.
        folder: PathBuf,
    },
    /// Rebuild summary.csv, summary.md and the plots from the runs of an output folder.
    Report {
        /// The output folder.
        folder: PathBuf,
        /// `paper`: print our rows beside the paper's Table 1.
        #[arg(long, value_name = "paper")]
        compare: Option<String>,
    },
}

fn load(config: &Path) -> Result<Spec, SimError> {
    Ok(mdh_sim::Config::from_file(config)?.validate()?)
}

fn print_outcome(spec: &Spec, out: &Outcome, compare: Option<&str>) -> Result<(), SimError> {
    if let Some(rows) = &out.summary {
        println!("{}", mdh_sim::results::table(rows));
        if let Some(c) = compare {
            if c != "paper" {
                return Err(SimError::Usage(format!(
                    "--compare {c:?}: only \"paper\" is known"
                )));
            }
            println!(
                "Beside the paper's Table 1:\n\n{}",
                mdh_sim::results::compare_paper(mdh_sim::problem_name(spec), rows)
            );
        }
        println!("results: {}", out.folder.display());
        for f in &out.files {
            println!("  {}", f.display());
        }
    }
    Ok(())
}

fn main_inner() -> Result<(), SimError> {
    match Cli::parse().command {
        Command::Run {
            config,
            threads,
            shard,
            resume: _,
            fresh,
            output,
            runs,
            quiet,
            compare,
        } => {
            let mut cfg = mdh_sim::Config::from_file(&config)?;
            if let Some(n) = runs {
                cfg.runs = n;
            }
            let spec = cfg.validate()?;
            let shard = match shard {
                Some(s) => Shard::parse(&s)?,
                None => Shard::ALL,
            };
            let opts = RunOptions {
                threads,
                shard,
                resume: true,
                quiet,
                output,
            };
            if fresh {
                let folder = opts
                    .output
                    .clone()
                    .unwrap_or_else(|| PathBuf::from(&spec.config.output));
                let runs = folder.join(shard.file_name());
                if runs.exists() {
                    std::fs::remove_file(&runs).map_err(|e| SimError::io(&runs, e))?;
                }
            }
            let start = std::time::Instant::now();
            let out = mdh_sim::run_experiment(&spec, &opts)?;
            eprintln!(
                "{}: {} runs done now, {} found finished, in {:.1} s",
                spec.config.name,
                out.ran,
                out.skipped,
                start.elapsed().as_secs_f64()
            );
            if out.summary.is_none() {
                println!(
                    "shard {}/{} written to {}; run `mdh merge {}` when all shards are done",
                    shard.index,
                    shard.count,
                    out.folder.join(shard.file_name()).display(),
                    out.folder.display()
                );
            }
            print_outcome(&spec, &out, compare.as_deref())
        }
        Command::Check { config } => {
            let spec = load(&config)?;
            println!(
                "{}: valid ({} sweep points x {} runs, hash {})",
                spec.config.name,
                spec.points.len(),
                spec.config.runs,
                spec.hash
            );
            Ok(())
        }
        Command::Merge { folder } => {
            let out = mdh_sim::merge(&folder)?;
            let spec = mdh_sim::load_folder_spec(&folder)?;
            print_outcome(&spec, &out, None)
        }
        Command::Report { folder, compare } => {
            let out = mdh_sim::report(&folder)?;
            let spec = mdh_sim::load_folder_spec(&folder)?;
            print_outcome(&spec, &out, compare.as_deref())
        }
    }
}

fn main() -> ExitCode {
    match main_inner() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("mdh: {e}");
            ExitCode::FAILURE
        }
    }
}
