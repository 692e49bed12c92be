//! The `mdh` command line over any [`Registry`]: `run`, `check`, `merge`, `report`, `figures`,
//! `compare`.
//!
//! The `mdh` binary calls [`main_with`] with the built-in problems; an outside crate calls it with
//! its own registry and gets the same commands, files and messages for its problems.

use crate::error::ExperimentError;
use crate::folder::{self, Outcome, RunOptions};
use crate::reports::{figures, results};
use crate::schema::Config;
use crate::spec::{Registry, Spec};
use crate::store::{self, CONFIG_FILE};
use clap::{Parser, Subcommand, ValueEnum};
use mdh_sim::Shard;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Hypothesis-driven planning experiments (MDH-BMDP).
#[derive(Debug, Parser)]
#[command(
    name = "mdh",
    version,
    about = "Hypothesis-driven planning experiments (MDH-BMDP)"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// What to print beside our results table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Compare {
    /// The problem's published results (for the built-in problems, the paper's Table 1).
    Paper,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run an experiment config; writes config.json, runs.jsonl, summary.csv/.md and plots.
    /// Finished runs of the same config in the output folder are kept and skipped (seeds fix
    /// every run, so they never need redoing; a torn last line is redone).
    Run {
        /// The JSON config file.
        config: PathBuf,
        /// Worker threads (0 = one per core; at most 1024, never more than there are runs).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Run only share I of N of the (sweep point, run) units, into runs-shard-I-of-N.jsonl.
        #[arg(long, value_name = "I/N")]
        shard: Option<Shard>,
        /// Start this shard's runs file over (only once the folder is checked to belong to this
        /// config).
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
        /// Also print the comparison with published results.
        #[arg(long, value_enum)]
        compare: Option<Compare>,
    },
    /// Choose w per hypothesis-reward kind of a config: the weight of best mean base reward whose
    /// success in time reaches --target, by an adaptive search over a log-spaced grid of
    /// weights (mdh-tune). Its runs are ordinary run records in OUTPUT (default: the config's
    /// output + "-tune"), so an interrupted tune resumes; writes tune.md, tune.json and one plot
    /// per kind. Exits 1 when a kind reaches the target at no tried weight (the report says the
    /// best found).
    Tune {
        /// The JSON config file (its sweep's reward kinds other than "none" are tuned).
        config: PathBuf,
        /// The success rate in time to reach, in (0, 1).
        #[arg(long)]
        target: f64,
        /// The smallest candidate weight [default: 1].
        #[arg(long)]
        min_weight: Option<f64>,
        /// The largest candidate weight [default: the kind's largest weight in the sweep].
        #[arg(long)]
        max_weight: Option<f64>,
        /// Runs per reward kind at most [default: 120].
        #[arg(long)]
        budget: Option<usize>,
        /// Candidate weights per kind, log-spaced over the range [default: 49].
        #[arg(long)]
        grid_points: Option<usize>,
        /// Worker threads (0 = one per core); the result is the same for any count.
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Output folder.
        #[arg(long)]
        output: Option<PathBuf>,
        /// Start the tune's runs file over.
        #[arg(long)]
        fresh: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Check a config without running it.
    Check {
        /// The JSON config file.
        config: PathBuf,
    },
    /// Merge the shard files of an output folder: check completeness, drop duplicates, summarise.
    Merge {
        /// The output folder, or a config file (its `output` folder).
        folder: PathBuf,
    },
    /// Draw the sweep panels of an output folder's runs (the paper's Figures 2 and 3 for any
    /// problem): the sweep over w per reward kind, the mean probability of the true hypothesis
    /// per weight, the b_H traces per sweep point.
    Figures {
        /// The output folder.
        folder: PathBuf,
        /// Where to write the panels (default: FOLDER/figures).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Compare output folders: one table (compare.md, compare.csv) and two plots (success in
    /// time, base reward), a row per (folder, sweep point) labelled by the folder's config name,
    /// and each later folder's paired differences from the first where their runs share seeds
    /// (same master seed and sweep order: a planner or filter against another, run by run).
    Compare {
        /// Two or more output folders.
        #[arg(required = true, num_args = 2..)]
        folders: Vec<PathBuf>,
        /// Where to write the comparison.
        #[arg(long, default_value = "results/compare")]
        out: PathBuf,
    },
    /// Rebuild summary.csv, summary.md and the plots from the runs of an output folder (an
    /// unfinished sweep is summarised as it is, and said to be incomplete).
    Report {
        /// The output folder.
        folder: PathBuf,
        /// Also print the comparison with published results.
        #[arg(long, value_enum)]
        compare: Option<Compare>,
    },
}

/// Loads and validates a config file.
pub fn load(config: &Path, registry: &Registry) -> Result<Spec, ExperimentError> {
    load_with_runs(config, None, registry)
}

/// Loads a config file, with `runs` (when given) in place of its run count, and validates it:
/// what `run --runs N` runs (and `cargo xtask`).
pub fn load_with_runs(
    config: &Path,
    runs: Option<usize>,
    registry: &Registry,
) -> Result<Spec, ExperimentError> {
    let mut cfg = Config::from_file(config)?;
    if let Some(n) = runs {
        cfg.runs = n;
    }
    cfg.validate(registry)
        .map_err(|source| ExperimentError::ConfigFile {
            path: config.to_path_buf(),
            source,
        })
}

/// `run` writes the resolved config to `OUTPUT/config.json`: refuses when that file is the input
/// config itself and would change (the user's file would be rewritten with defaults and another
/// run count). Running a folder's own `config.json` unchanged is fine.
fn refuse_overwriting_input(
    config: &Path,
    spec: &Spec,
    opts: &RunOptions,
) -> Result<(), ExperimentError> {
    let folder = opts
        .output
        .clone()
        .unwrap_or_else(|| PathBuf::from(&spec.config.output));
    let target = folder.join(CONFIG_FILE);
    let same = match (
        std::fs::canonicalize(config),
        std::fs::canonicalize(&target),
    ) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if !same {
        return Ok(());
    }
    let now = std::fs::read_to_string(config).map_err(|e| ExperimentError::io(config, e))?;
    if now == folder::resolved_config_text(spec, &folder)? {
        return Ok(());
    }
    Err(ExperimentError::Usage(format!(
        "{} is the output folder's {}, which run rewrites with the resolved config (defaults \
         filled in, this run count): copy it elsewhere or choose another output folder \
         (--output)",
        config.display(),
        CONFIG_FILE
    )))
}

/// The name this program was started as (the file name of `argv[0]`, e.g. `mdh` or an outside
/// crate's own binary), for messages and hints; `mdh` when it cannot be told.
pub fn program_name() -> String {
    std::env::args_os()
        .next()
        .as_deref()
        .map(Path::new)
        .and_then(Path::file_stem)
        .and_then(|s| s.to_str())
        .filter(|s| !s.is_empty())
        .unwrap_or("mdh")
        .to_string()
}

fn print_outcome(spec: &Spec, out: &Outcome, compare: Option<Compare>) {
    let bin = program_name();
    for note in &out.notes {
        eprintln!("{bin}: note: {note}");
    }
    if let Some(rows) = &out.summary {
        println!("{}", results::table(rows));
        let paired = results::paired_differences(spec, &out.records);
        if !paired.is_empty() {
            println!(
                "Paired on common seeds (later point minus earlier, run by run):\n\n{}",
                results::paired_table(&paired)
            );
        }
        if compare == Some(Compare::Paper) {
            match spec.problem.reference() {
                Some(r) => println!("Beside {}:\n\n{}", r.source, results::compare(r, rows)),
                None => println!("({} has no published results to compare with)", spec.name()),
            }
        }
        println!("results: {}", out.folder.display());
        for f in &out.files {
            println!("  {}", f.display());
        }
    }
    if !out.missing.is_empty() {
        eprintln!(
            "{bin}: incomplete: {} of {} runs are missing from {}, e.g. {} (the summary covers the \
             runs that are there)",
            out.missing.len(),
            out.missing.len() + out.records.len(),
            out.folder.display(),
            store::list_units(&out.missing)
        );
    }
}

/// Runs one parsed command line.
pub fn run(cli: Cli, registry: &Registry) -> Result<(), ExperimentError> {
    if matches!(
        cli.command,
        Command::Run { .. } | Command::Check { .. } | Command::Tune { .. }
    ) {
        // The vector level is an environment setting, not a config field: a bad MDH_SIMD is
        // reported as itself, before any config is read.
        mdh_core::Vectorizer::from_env()?;
    }
    match cli.command {
        Command::Run {
            config,
            threads,
            shard,
            fresh,
            output,
            runs,
            quiet,
            compare,
        } => {
            let spec = load_with_runs(&config, runs, registry)?;
            let shard = shard.unwrap_or(Shard::ALL);
            let opts = RunOptions {
                threads,
                shard,
                fresh,
                quiet,
                output,
            };
            refuse_overwriting_input(&config, &spec, &opts)?;
            let start = std::time::Instant::now();
            let out = folder::run_experiment(&spec, &opts)?;
            eprintln!(
                "{}: {} runs done now, {} found finished, in {:.1} s",
                spec.name(),
                out.ran,
                out.skipped,
                start.elapsed().as_secs_f64()
            );
            if out.summary.is_none() {
                println!(
                    "shard {shard} written to {}; run `{} merge {}` when all shards are done",
                    out.folder.join(store::shard_file_name(shard)).display(),
                    program_name(),
                    out.folder.display()
                );
            }
            print_outcome(&spec, &out, compare);
            Ok(())
        }
        Command::Tune {
            config,
            target,
            min_weight,
            max_weight,
            budget,
            grid_points,
            threads,
            output,
            fresh,
            quiet,
        } => {
            let cfg = Config::from_file(&config)?;
            let opts = crate::tune::TuneOptions {
                min_weight,
                max_weight,
                budget,
                grid_points,
                run: RunOptions {
                    threads,
                    shard: Shard::ALL,
                    fresh,
                    quiet,
                    output,
                },
                ..crate::tune::TuneOptions::new(target)
            };
            let start = std::time::Instant::now();
            let out = crate::tune::tune(&cfg, registry, &opts)?;
            println!("{}", out.report.to_markdown());
            eprintln!(
                "{}: {} runs done now, in {:.1} s; results: {}",
                cfg.name,
                out.ran,
                start.elapsed().as_secs_f64(),
                out.folder.display()
            );
            for f in &out.files {
                println!("  {}", f.display());
            }
            for k in &out.report.kinds {
                k.chosen()
                    .map_err(|e| ExperimentError::Usage(e.to_string()))?;
            }
            Ok(())
        }
        Command::Check { config } => {
            let spec = load(&config, registry)?;
            println!(
                "{}: valid ({} sweep points x {} runs, hash {})",
                spec.name(),
                spec.points.len(),
                spec.runs(),
                spec.hash
            );
            Ok(())
        }
        Command::Merge { folder } => {
            let folder = if folder.is_file() {
                PathBuf::from(Config::from_file(&folder)?.output)
            } else {
                folder
            };
            let out = folder::merge(&folder, registry)?;
            let spec = folder::load_folder_spec(&folder, registry)?;
            print_outcome(&spec, &out, None);
            Ok(())
        }
        Command::Figures { folder, out } => {
            let (spec, records, notes) = folder::load_folder(&folder, registry)?;
            for note in notes {
                eprintln!("{}: note: {note}", program_name());
            }
            let out = out.unwrap_or_else(|| folder.join("figures"));
            for f in figures::write_figures(&spec, &records, &out)? {
                println!("{}", f.display());
            }
            Ok(())
        }
        Command::Compare { folders, out } => {
            let mut experiments = Vec::new();
            let mut loaded = Vec::new();
            for folder in &folders {
                let (spec, records, notes) = folder::load_folder(folder, registry)?;
                for note in notes {
                    eprintln!("{}: note: {note}", program_name());
                }
                let mut name = spec.name().to_string();
                // Two folders of one config are told apart by their folder names.
                if experiments
                    .iter()
                    .any(|e: &figures::Compared| e.name == name)
                {
                    name = format!("{name} ({})", folder.display());
                }
                experiments.push(figures::Compared {
                    name: name.clone(),
                    rows: results::summarise(&spec, &records),
                });
                loaded.push((name, spec, records));
            }
            // Every later folder against the first, run by run where their seeds agree.
            let paired: Vec<results::PairedRow> = loaded
                .iter()
                .skip(1)
                .flat_map(|(n, s, r)| {
                    let (n0, s0, r0) = &loaded[0];
                    results::paired_between((n0, s0, r0), (n, s, r))
                })
                .collect();
            let files = figures::write_comparison(&experiments, &paired, &out)?;
            let md = std::fs::read_to_string(&files[0])
                .map_err(|e| ExperimentError::io(&files[0], e))?;
            println!("{md}");
            for f in files {
                println!("  {}", f.display());
            }
            Ok(())
        }
        Command::Report { folder, compare } => {
            let out = folder::report(&folder, registry)?;
            let spec = folder::load_folder_spec(&folder, registry)?;
            print_outcome(&spec, &out, compare);
            Ok(())
        }
    }
}

/// The whole `mdh` program over `registry`: parses the process arguments (usage errors print
/// clap's message and exit 2), runs the command, prints an error with its causes and exits 1 on
/// failure.
pub fn main_with(registry: Registry) -> ExitCode {
    use clap::{CommandFactory, FromArgMatches};
    let bin = program_name();
    // Help and usage messages carry the program's own name, not `mdh`.
    let matches = Cli::command()
        .name(&*Box::leak(bin.clone().into_boxed_str()))
        .bin_name(bin.clone())
        .get_matches();
    let cli = match Cli::from_arg_matches(&matches) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    match run(cli, &registry) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let mut msg = format!("{bin}: {e}");
            let mut source = std::error::Error::source(&e);
            // Causes already in the message (transparent wrappers) are not repeated.
            while let Some(s) = source {
                let text = s.to_string();
                if !msg.contains(&text) {
                    msg.push_str(&format!("\n  caused by: {text}"));
                }
                source = s.source();
            }
            eprintln!("{msg}");
            ExitCode::FAILURE
        }
    }
}
