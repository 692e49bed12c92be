//! `cargo xtask experiment paper|vdptrack|sda [--quick] [--threads N] [--fresh]`: the paper's
//! experiments.
//!
//! * `paper`: both problems' Table 1 rows (`configs/vdptrack.json`, `configs/sda.json`, 50 runs
//!   per row), then the VDPTrack rows that separate our filter's changes (`vdptrack-factored`,
//!   `-factored-independent`, `-per-substep`, `-box05`), then rewrites the generated part of
//!   `docs/experiments/results.md` (our rows beside the paper's, the wall time of each experiment,
//!   the planning time per step of each row), keeping its hand-written part.
//! * `vdptrack` / `sda`: one of them; prints the comparison and writes it to
//!   `results/<name>/comparison.md`.
//! * `--quick`: the `-quick` configs (a few runs); with `paper` the report goes to
//!   `results/paper-quick.md` instead of the docs.
//! * `figures [--vdptrack FOLDER] [--sda FOLDER] [--out DIR]`: the panels of the paper's Figures 2
//!   and 3 (`fig2a.svg` ... `fig2f.svg`, `fig3-vdptrack.svg`, `fig3-sda.svg`) from the stored
//!   runs of the weight sweeps, into `docs/experiments/figures/`; with only one of the two
//!   options, only that problem's panels (so the SDA panels need no VDPTrack sweep).
//!
//! * `planners [--budgets 0.1,0.5] [--runs N] [--problems vdptrack,sda] [--fresh] [--stored]`:
//!   the head-to-head of DPW over the MM-PF and MdhPomcpow at equal time per step
//!   (`configs/planners/`), into docs/experiments/planners.md and its figures.
//! * `tree-particles [--threads N] [--fresh] [--stored]`: the in-tree particle budget study on VDPTrack
//!   (`configs/tree-particles/`), into docs/experiments/vdptrack.md and its figures.
//!
//! Results go to `results/<config name>/` (as `mdh run`): an interrupted run continues where it
//! stopped (seeds fix every run), `--fresh` starts it over.

use crate::common::{load_average, rewrite_block, root};
use mdh_core::HypothesisRewardKind;
use mdh_experiment::results::{binomial_se, markdown_table, ms, steps_cell, success_in_time};
use mdh_experiment::{RunOptions, Spec, SummaryRow, figures};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `cargo xtask experiment ...`.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum Experiment {
    /// Both problems' Table 1 rows and the VDPTrack rows that separate our filter's changes;
    /// rewrites the generated part of docs/experiments/results.md (`--quick`:
    /// results/paper-quick.md).
    Paper(RunArgs),
    /// VDPTrack's Table 1 rows, with the comparison in results/vdptrack/comparison.md.
    Vdptrack(RunArgs),
    /// SDA's Table 1 rows, with the comparison in results/sda/comparison.md.
    Sda(RunArgs),
    /// The panels of the paper's Figures 2 and 3 from the stored weight sweeps.
    Figures(FigureArgs),
    /// The head-to-head of DPW and MdhPomcpow at equal time per step.
    Planners(PlannerArgs),
    /// PFT-DPW's in-tree particle budget on VDPTrack.
    TreeParticles(TreeParticleArgs),
    /// The calibration study of VDPTrack's hypothesis belief (its own options).
    Calibration {
        /// The study's options, as `cargo xtask experiment calibration --help` lists them.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
}

/// Options of `paper`, `vdptrack` and `sda`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// The `-quick` configs (a few runs).
    #[arg(long)]
    quick: bool,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Start the runs over instead of continuing them.
    #[arg(long)]
    fresh: bool,
}

/// Options of `figures`.
#[derive(Debug, Clone, clap::Args)]
pub struct FigureArgs {
    /// The VDPTrack sweep folder (default results/vdptrack-sweep).
    #[arg(long)]
    vdptrack: Option<PathBuf>,
    /// The SDA sweep folder (default results/sda-sweep).
    #[arg(long)]
    sda: Option<PathBuf>,
    /// Where the SVGs go (default docs/experiments/figures).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Options of `planners`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlannerArgs {
    /// The time budgets per step, in seconds, as in the configs' names.
    #[arg(long, value_delimiter = ',', default_values = ["0.1", "0.5"])]
    budgets: Vec<String>,
    /// Runs per sweep point instead of the configs' (then the report goes to results/planners.md).
    #[arg(long)]
    runs: Option<usize>,
    /// The problems.
    #[arg(long, value_delimiter = ',', default_values = ["vdptrack", "sda"])]
    problems: Vec<String>,
    /// Start the runs over instead of continuing them.
    #[arg(long)]
    fresh: bool,
    /// Summarise the stored runs without running any (an unfinished config is summarised as it
    /// is; the table's runs column says how many).
    #[arg(long, conflicts_with_all = ["fresh", "runs"])]
    stored: bool,
}

/// Options of `tree-particles`.
#[derive(Debug, Clone, clap::Args)]
pub struct TreeParticleArgs {
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Start the runs over instead of continuing them.
    #[arg(long)]
    fresh: bool,
    /// Summarise the stored runs without running any.
    #[arg(long)]
    stored: bool,
}

struct Done {
    spec: Spec,
    rows: Vec<SummaryRow>,
    wall_s: f64,
    folder: PathBuf,
}

fn run_one(
    config: &Path,
    threads: usize,
    fresh: bool,
    runs: Option<usize>,
) -> Result<Done, String> {
    let spec = mdh_experiment::cli::load_with_runs(config, runs, &mdh_adapters::builtin())
        .map_err(|e| e.to_string())?;
    let folder = root().join("results").join(spec.name());
    eprintln!(
        "xtask: {} ({} points x {} runs) -> {}",
        spec.name(),
        spec.points.len(),
        spec.runs(),
        folder.display()
    );
    let start = Instant::now();
    let out = mdh_experiment::run_experiment(
        &spec,
        &RunOptions {
            threads,
            fresh,
            quiet: false,
            output: Some(folder.clone()),
            ..Default::default()
        },
    )
    .map_err(|e| e.to_string())?;
    let wall_s = start.elapsed().as_secs_f64();
    let rows = out.summary.ok_or("no summary")?;
    Ok(Done {
        spec,
        rows,
        wall_s,
        folder,
    })
}

/// One experiment's section of the report: heading, the config's description from
/// [`PAPER_CONFIGS`] (when it has one), conditions, the comparison with the paper, our table and
/// the timing per row.
fn section(d: &Done, threads: usize) -> String {
    let name = d.spec.name();
    let note = PAPER_CONFIGS
        .iter()
        .find(|(n, _)| *n == name)
        .map_or(String::new(), |(_, note)| format!("{note}\n\n"));
    let mut s = format!(
        "## {name} (`configs/{name}.json`)\n\n{note}{} runs per row, master seed {}, {} threads; \
         wall time of the whole experiment {:.0} s ({:.1} min). Results in `{}`.\n\n",
        d.spec.runs(),
        d.spec.seed,
        if threads == 0 {
            "all".to_string()
        } else {
            threads.to_string()
        },
        d.wall_s,
        d.wall_s / 60.0,
        d.folder.strip_prefix(root()).unwrap_or(&d.folder).display()
    );
    match d.spec.problem.reference() {
        Some(r) => s.push_str(&mdh_experiment::results::compare(r, &d.rows)),
        None => s.push_str("(no published results to compare with)\n"),
    }
    s.push_str("\nOur full table:\n\n");
    s.push_str(&mdh_experiment::results::table(&d.rows));
    s.push_str(
        "\nTiming per row (run-seconds = the runs' wall times added up, i.e. single-thread time; \
         the row's share of the experiment's wall time is about run-seconds / threads):\n\n",
    );
    s.push_str(&markdown_table(
        &[
            "rho_H",
            "run-seconds",
            "planning ms per step",
            "tree queries per step",
        ],
        d.rows.iter().map(|r| {
            vec![
                r.label.clone(),
                format!("{:.0}", r.run_seconds),
                format!("{:.1}", r.plan_time_ms),
                format!("{:.0}", r.queries_per_step),
            ]
        }),
    ));
    s.push('\n');
    s
}

/// What one figure panel draws.
enum Panel {
    Sweep(HypothesisRewardKind),
    MeanProbability(f64),
    Modes(f64),
}

/// The panels of one problem's figures, drawn from one sweep folder.
struct FigureSet<'a> {
    problem: &'a str,
    folder: &'a Path,
    config: &'a str,
    panels: [(&'a str, Panel); 4],
}

/// `cargo xtask experiment figures [--vdptrack FOLDER] [--sda FOLDER] [--out DIR]`: every panel
/// of the paper's Figures 2 and 3 from the stored runs of the two weight sweeps
/// (`configs/vdptrack-sweep.json`, the paper's joint MM-PF; `configs/sda-sweep.json`; default
/// folders `results/<name>`; `--vdptrack results/vdptrack-sweep-factored` draws our factored
/// filter's sweep instead),
/// one SVG per panel in `docs/experiments/figures/`. Given only one of `--vdptrack` / `--sda`,
/// only that problem's panels are drawn; given neither, both default folders are, and one that does
/// not exist is skipped with a note (an error when both are missing).
fn figures(args: FigureArgs) -> Result<(), String> {
    let (given_vdp, given_sda) = (args.vdptrack.is_some(), args.sda.is_some());
    let vdp = args
        .vdptrack
        .unwrap_or_else(|| root().join("results").join("vdptrack-sweep"));
    let sda = args
        .sda
        .unwrap_or_else(|| root().join("results").join("sda-sweep"));
    let out = args
        .out
        .unwrap_or_else(|| root().join("docs").join("experiments").join("figures"));
    let reg = mdh_adapters::builtin();
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    use HypothesisRewardKind::{NegativeEntropy, ResolutionTime};
    let sets = [
        FigureSet {
            problem: "VDPTrack",
            folder: &vdp,
            config: "configs/vdptrack-sweep.json",
            panels: [
                ("fig2a", Panel::Sweep(ResolutionTime)),
                ("fig2b", Panel::Sweep(NegativeEntropy)),
                ("fig2c", Panel::MeanProbability(50.0)),
                ("fig3-vdptrack", Panel::Modes(50.0)),
            ],
        },
        FigureSet {
            problem: "SDA",
            folder: &sda,
            config: "configs/sda-sweep.json",
            panels: [
                ("fig2d", Panel::Sweep(ResolutionTime)),
                ("fig2e", Panel::Sweep(NegativeEntropy)),
                ("fig2f", Panel::MeanProbability(150.0)),
                ("fig3-sda", Panel::Modes(150.0)),
            ],
        },
    ];
    let wanted = |problem: &str, folder: &Path| match (given_vdp, given_sda) {
        (false, false) => folder.exists(),
        _ => (problem == "VDPTrack" && given_vdp) || (problem == "SDA" && given_sda),
    };
    if !sets.iter().any(|s| wanted(s.problem, s.folder)) {
        return Err(format!(
            "neither {} nor {} exists (run `mdh run configs/vdptrack-sweep.json` or \
             `mdh run configs/sda-sweep.json` first, or pass the folders with --vdptrack / --sda)",
            vdp.display(),
            sda.display()
        ));
    }
    for FigureSet {
        problem,
        folder,
        config,
        panels,
    } in &sets
    {
        if !wanted(problem, folder) {
            if !(given_vdp || given_sda) {
                eprintln!(
                    "xtask: {} does not exist; skipping the {problem} panels",
                    folder.display()
                );
            }
            continue;
        }
        let spec = mdh_experiment::load_folder_spec(folder, &reg).map_err(|e| {
            format!(
                "{e}\n(run `mdh run {config}` first, or pass the folder with --{})",
                problem.to_lowercase()
            )
        })?;
        let records =
            mdh_experiment::store::read_folder_runs(folder, &spec).map_err(|e| e.to_string())?;
        let missing = mdh_experiment::store::missing_units(&spec, &records);
        if !missing.is_empty() {
            eprintln!(
                "xtask: {}: {} of {} runs missing; drawing the ones there",
                folder.display(),
                missing.len(),
                missing.len() + records.len()
            );
        }
        for (name, panel) in panels {
            let svg = match panel {
                Panel::Sweep(kind) => figures::sweep_panel(
                    &format!(
                        "{problem}: {kind} reward, sweep over w ({} runs per w)",
                        spec.runs()
                    ),
                    &spec,
                    &records,
                    *kind,
                ),
                Panel::MeanProbability(w) => figures::mean_probability_panel(
                    &format!("{problem}: mean probability of the true hypothesis, w = {w}"),
                    &spec,
                    &records,
                    *w,
                ),
                Panel::Modes(w) => {
                    let point = spec
                        .points
                        .iter()
                        .find(|p| p.reward == ResolutionTime && p.weight == *w)
                        .ok_or(format!(
                            "{}: the sweep has no resolution_time w={w} point",
                            folder.display()
                        ))?;
                    figures::mode_traces_panel(
                        &format!("{problem}: b_H traces, resolution time w = {w}"),
                        &spec,
                        &records,
                        point.index,
                    )
                }
            };
            let path = out.join(format!("{name}.svg"));
            std::fs::write(&path, svg).map_err(|e| format!("{}: {e}", path.display()))?;
            eprintln!("xtask: wrote {}", path.display());
        }
    }
    Ok(())
}

/// The planners of the head-to-head, as named in `configs/planners/<problem>-<planner>-<budget>s.json`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum HeadToHead {
    /// PFT-DPW over the MM-PF (`configs/planners/<problem>-dpw-<budget>s.json`).
    Dpw,
    /// MdhPomcpow (`configs/planners/<problem>-pomcpow-<budget>s.json`).
    Pomcpow,
}

impl HeadToHead {
    /// Both, in the order of the tables and figures.
    const ALL: [Self; 2] = [Self::Dpw, Self::Pomcpow];

    /// The planner's part of its configs' names.
    fn config_name(self) -> &'static str {
        match self {
            Self::Dpw => "dpw",
            Self::Pomcpow => "pomcpow",
        }
    }

    /// Its name in tables and legends.
    fn label(self) -> &'static str {
        match self {
            Self::Dpw => "DPW",
            Self::Pomcpow => "MdhPomcpow",
        }
    }
}

/// One column of the head-to-head: a planner at a budget, and its runs.
struct Entry {
    planner: HeadToHead,
    /// `"<label>, <budget> s"`.
    name: String,
    done: Done,
}

/// `cargo xtask experiment planners [--budgets 0.1,0.5] [--runs N] [--problems vdptrack,sda]
/// [--fresh] [--stored]` (`--stored`: summarise the stored runs without running any): the
/// planner head-to-head of docs/experiments/planners.md. For every problem and
/// time budget it runs `configs/planners/<problem>-dpw-<budget>s.json` and
/// `configs/planners/<problem>-pomcpow-<budget>s.json` at the same time, one thread each, so that
/// both planners see the same machine load, then rewrites the block between the
/// `<!-- head-to-head -->` markers of docs/experiments/planners.md (with `--runs`: writes
/// `results/planners.md` instead) and draws `docs/experiments/figures/planners-<problem>-*.svg`.
fn planners(args: PlannerArgs) -> Result<(), String> {
    let PlannerArgs {
        budgets,
        runs,
        problems,
        fresh,
        stored,
    } = args;
    let mut text = format!(
        "Generated by `cargo xtask experiment planners --budgets {}{}{}` on a machine with {} \
         cores (load average when the report was written: {}; the conditions of the runs \
         themselves are on the page). Each pair of configs ran at the same time, one \
         thread each. Numbers are mean (SEM); base reward is the discounted base reward with \
         the true states, return adds the discounted `w rho_H` the planner is paid (the \
         objective both planners maximise); success rates have the binomial SE \
         `sqrt(p (1 - p) / n)` in brackets; steps to decide are averaged over the runs that \
         decided (their count after the comma).\n\n",
        budgets.join(","),
        runs.map_or(String::new(), |n| format!(" --runs {n}")),
        if stored { " --stored" } else { "" },
        std::thread::available_parallelism().map_or(1, |n| n.get()),
        load_average(),
    );
    let figures_dir = root().join("docs").join("experiments").join("figures");
    for problem in &problems {
        let mut series: Vec<Entry> = Vec::new();
        for budget in &budgets {
            let configs: Vec<PathBuf> = HeadToHead::ALL
                .iter()
                .map(|p| {
                    root()
                        .join("configs")
                        .join("planners")
                        .join(format!("{problem}-{}-{budget}s.json", p.config_name()))
                })
                .collect();
            let done: Vec<Result<Done, String>> = std::thread::scope(|s| {
                let handles: Vec<_> = configs
                    .iter()
                    .map(|c| {
                        s.spawn(move || {
                            if stored {
                                stored_rows(c)
                            } else {
                                run_one(c, 1, fresh, runs)
                            }
                        })
                    })
                    .collect();
                handles
                    .into_iter()
                    .map(|h| h.join().unwrap_or_else(|_| Err("a run panicked".into())))
                    .collect()
            });
            for (&planner, d) in HeadToHead::ALL.iter().zip(done) {
                series.push(Entry {
                    planner,
                    name: format!("{}, {budget} s", planner.label()),
                    done: d?,
                });
            }
        }
        // Planner-major order: each planner's budgets side by side.
        series.sort_by_key(|e| e.planner);
        text.push_str(&head_to_head_table(problem, &series));
        if runs.is_none() {
            for (metric, svg) in head_to_head_figures(problem, &series) {
                let path = figures_dir.join(format!("planners-{problem}-{metric}.svg"));
                std::fs::write(&path, svg).map_err(|e| format!("{}: {e}", path.display()))?;
                eprintln!("xtask: wrote {}", path.display());
            }
        }
    }
    println!("{text}");
    if runs.is_some() {
        let path = root().join("results").join("planners.md");
        std::fs::write(&path, &text).map_err(|e| format!("{}: {e}", path.display()))?;
        eprintln!("xtask: wrote {}", path.display());
        return Ok(());
    }
    rewrite_block(
        &root().join("docs").join("experiments").join("planners.md"),
        "head-to-head",
        &text,
    )
}

/// The summary of the runs stored for `config` (in `results/<name>`), without running any:
/// an unfinished experiment is summarised as it is.
fn stored_rows(config: &Path) -> Result<Done, String> {
    let reg = mdh_adapters::builtin();
    let spec = mdh_experiment::cli::load(config, &reg).map_err(|e| e.to_string())?;
    let folder = root().join("results").join(spec.name());
    let out = mdh_experiment::report(&folder, &reg).map_err(|e| e.to_string())?;
    if !out.missing.is_empty() {
        eprintln!(
            "xtask: {}: {} runs missing, summarising the {} there",
            folder.display(),
            out.missing.len(),
            out.records.len()
        );
    }
    Ok(Done {
        spec,
        rows: out.summary.ok_or("no summary")?,
        wall_s: 0.0,
        folder,
    })
}

/// The particle counts per tree node of `cargo xtask experiment tree-particles`.
const TREE_PARTICLES: [usize; 4] = [25, 50, 100, 250];

/// `cargo xtask experiment tree-particles [--threads N] [--fresh] [--stored]`: PFT-DPW's in-tree
/// particle budget on VDPTrack (`--stored`: summarise the stored runs without running any). Runs `configs/tree-particles/<filter>-<n>.json` (joint and factored MM-PF,
/// resolution time w 50 and entropy w 50, 20 runs each, the real belief at 250 particles), then
/// rewrites the `<!-- tree-particles -->` block of docs/experiments/vdptrack.md and draws
/// `docs/experiments/figures/tree-particles-*.svg`.
fn tree_particles(args: TreeParticleArgs) -> Result<(), String> {
    let TreeParticleArgs {
        threads,
        fresh,
        stored,
    } = args;
    use mdh_experiment::MeanSem;
    use mdh_experiment::figures::{LineSeries, lines_panel};
    let mut text = String::from(
        "Generated by `cargo xtask experiment tree-particles`. Mean (SEM); success in time with \
         its binomial SE; 1,000 tree queries per step; planning time per step on this 2-core \
         machine, 2 threads.\n\n",
    );
    let mut table: Vec<Vec<String>> = Vec::new();
    let mut success: Vec<LineSeries> = Vec::new();
    let mut base: Vec<LineSeries> = Vec::new();
    let mut speed: Vec<LineSeries> = Vec::new();
    for filter in ["joint", "factored"] {
        let mut done = Vec::new();
        for n in TREE_PARTICLES {
            let config = root()
                .join("configs")
                .join("tree-particles")
                .join(format!("{filter}-{n}.json"));
            done.push((
                n,
                if stored {
                    stored_rows(&config)?
                } else {
                    run_one(&config, threads, fresh, None)?
                },
            ));
        }
        let points = done.first().map_or(0, |(_, d)| d.rows.len());
        for p in 0..points {
            // Short enough for the legend: "factored, res. time w=50".
            let label = format!(
                "{filter}, {}",
                done[0].1.rows[p]
                    .label
                    .replace("resolution_time", "res. time")
            );
            let dashed = filter == "factored";
            let (mut s, mut b, mut q) = (Vec::new(), Vec::new(), Vec::new());
            for (n, d) in &done {
                let r = &d.rows[p];
                table.push(vec![
                    filter.to_string(),
                    n.to_string(),
                    r.label.clone(),
                    r.runs.to_string(),
                    ms(&r.base_reward, 2),
                    format!("{}, {}", ms(&r.steps_to_decide, 2), r.runs_with_decision),
                    percent_se(r.success_in_time_pct, r.runs),
                    format!("{:.0}", r.plan_time_ms),
                    format!(
                        "{:.0}",
                        1000.0 * r.queries_per_step / r.plan_time_ms.max(1e-9)
                    ),
                ]);
                let x = *n as f64;
                s.push((x, success_in_time(r)));
                b.push((x, r.base_reward));
                q.push((
                    x,
                    MeanSem {
                        mean: r.plan_time_ms,
                        sem: 0.0,
                        n: r.runs,
                    },
                ));
            }
            success.push(LineSeries {
                label: label.clone(),
                points: s,
                dashed,
            });
            base.push(LineSeries {
                label: label.clone(),
                points: b,
                dashed,
            });
            speed.push(LineSeries {
                label,
                points: q,
                dashed,
            });
        }
    }
    text.push_str(&markdown_table(
        &[
            "filter",
            "tree_particles",
            "rho_H",
            "runs",
            "base reward",
            "steps to decide, decided",
            "success in time %",
            "planning ms per step",
            "tree queries per s",
        ],
        table,
    ));
    text.push('\n');
    println!("{text}");
    let dir = root().join("docs").join("experiments").join("figures");
    let x = "particles per hypothesis in a tree node (tree_particles)";
    for (name, svg) in [
        (
            "tree-particles-success",
            lines_panel(
                "VDPTrack: success in time against tree_particles",
                x,
                "success in time %",
                Some((0.0, 100.0)),
                &success,
            ),
        ),
        (
            "tree-particles-base-reward",
            lines_panel(
                "VDPTrack: base reward against tree_particles",
                x,
                "discounted base reward",
                None,
                &base,
            ),
        ),
        (
            "tree-particles-plan-time",
            lines_panel(
                "VDPTrack: planning time per step (1,000 queries)",
                x,
                "ms per step",
                None,
                &speed,
            ),
        ),
    ] {
        let path = dir.join(format!("{name}.svg"));
        std::fs::write(&path, svg).map_err(|e| format!("{}: {e}", path.display()))?;
        eprintln!("xtask: wrote {}", path.display());
    }
    rewrite_block(
        &root().join("docs").join("experiments").join("vdptrack.md"),
        "tree-particles",
        &text,
    )
}

/// One problem's head-to-head table: a line per (row, planner and budget).
fn head_to_head_table(problem: &str, series: &[Entry]) -> String {
    let points = series.first().map_or(0, |e| e.done.rows.len());
    let rows = (0..points).flat_map(|i| {
        series.iter().filter_map(move |Entry { name, done, .. }| {
            // A point with no stored run (an unfinished `--stored` summary) has no row.
            let r = done.rows.get(i).filter(|r| r.runs > 0)?;
            Some(vec![
                r.label.clone(),
                name.clone(),
                r.runs.to_string(),
                ms(&r.base_reward, 2),
                r.discounted_return
                    .as_ref()
                    .map_or_else(|| "n/a".to_string(), |m| ms(m, 2)),
                format!("{}, {}", steps_cell(r), r.runs_with_decision),
                percent_se(r.success_in_time_pct, r.runs),
                percent_se(r.success_late_pct, r.runs),
                format!("{:.2}", r.plan_changes.mean),
                format!("{:.0}", r.queries_per_step),
                format!("{:.0}", r.plan_time_ms),
            ])
        })
    });
    let table = markdown_table(
        &[
            "rho_H",
            "planner, time per step",
            "runs",
            "base reward",
            "return (base + w rho_H)",
            "steps to decide, decided",
            "success in time %",
            "success late %",
            "plan changes",
            "tree queries per step",
            "planning ms per step",
        ],
        rows,
    );
    format!("### {problem}\n\n{table}\n")
}

/// A success rate in % with its binomial SE in brackets, `34 (7)`.
fn percent_se(pct: f64, runs: usize) -> String {
    format!("{pct:.0} ({:.0})", binomial_se(pct, runs))
}

/// The head-to-head plots of one problem: success in time and base reward, a group per row.
fn head_to_head_figures(problem: &str, series: &[Entry]) -> Vec<(&'static str, String)> {
    use mdh_experiment::MeanSem;
    use mdh_experiment::figures::{BarSeries, grouped_bars_panel};
    let groups: Vec<String> = series
        .first()
        .map(|e| {
            e.done
                .rows
                .iter()
                .map(|r| r.label.replace("resolution_time", "res. time"))
                .collect()
        })
        .unwrap_or_default();
    // One hue per planner, darker for the larger budget.
    const SHADES: [[&str; 3]; 2] = [
        ["#9ecae1", "#3182bd", "#08519c"],
        ["#fdae6b", "#e6550d", "#a63603"],
    ];
    let mut seen = [0usize; 2];
    let colors: Vec<String> = series
        .iter()
        .map(|e| {
            let p = e.planner as usize;
            let shade = SHADES[p][seen[p].min(2)];
            seen[p] += 1;
            shade.to_string()
        })
        .collect();
    let bars = |f: &dyn Fn(&SummaryRow) -> MeanSem| -> Vec<BarSeries> {
        series
            .iter()
            .zip(&colors)
            .map(|(e, color)| BarSeries {
                label: e.name.clone(),
                values: e
                    .done
                    .rows
                    .iter()
                    .map(|r| (r.runs > 0).then(|| f(r)))
                    .collect(),
                color: Some(color.clone()),
            })
            .collect()
    };
    vec![
        (
            "success",
            grouped_bars_panel(
                &format!("{problem}: success in time (binomial SE)"),
                "success in time %",
                &groups,
                &bars(&success_in_time),
            ),
        ),
        (
            "base-reward",
            grouped_bars_panel(
                &format!("{problem}: base reward (SEM)"),
                "discounted base reward",
                &groups,
                &bars(&|r| r.base_reward),
            ),
        ),
    ]
}

/// The configs of `cargo xtask experiment paper`, in order, with what each one is: the paper's
/// Table 1 (VDPTrack with the paper's joint MM-PF, SDA), then the VDPTrack rows that separate our
/// filter's changes (issue 13).
const PAPER_CONFIGS: &[(&str, &str)] = &[
    (
        "vdptrack",
        "The paper's filter: the joint MM-PF, 250 particles per hypothesis, independent random \
         numbers per hypothesis, noise added once per decision step; box [-4, 4]^2, step 0.5.",
    ),
    (
        "sda",
        "The Table 1 scenario of docs/experiments/sda.md: a revisit-driven nominal plan that does \
         not look at the object of interest before tau, panel B = 1.1, a UKF per hypothesis.",
    ),
    (
        "vdptrack-pomcpow",
        "Table 1's VDPTrack rows planned by MdhPomcpow (POMCPOW over (hypothesis, state) \
         particles, a node b_H from bags of 64 particles per hypothesis; docs/experiments/planners.md) \
         at 100 queries per step (the smallest budget at which no Table 1 row is worse than \
         DPW's at 1,000), from the same joint MM-PF.",
    ),
    (
        "sda-pomcpow",
        "Table 1's SDA rows planned by MdhPomcpow at 100 queries per step, from the same GM-UKF \
         (`check_repeat_obs` false).",
    ),
    (
        "vdptrack-factored",
        "Our filter: one particle set per object (250 each), plus common random numbers across \
         the hypotheses' filters. The README's headline rows.",
    ),
    (
        "vdptrack-factored-independent",
        "The factored filter with independent random numbers per hypothesis: the effect of \
         factoring alone.",
    ),
    (
        "vdptrack-per-substep",
        "The paper's joint filter with the noise rule of the paper's text (`noise_rule: \
         \"per_substep\"`: process noise after each RK4 substep).",
    ),
    (
        "vdptrack-box05",
        "The paper's joint filter with the initial box and step of the paper's text: \
         [-0.5, 0)^2 and a decision step of 0.1 (dt 0.05 x 2 RK4 substeps).",
    ),
];

/// Entry point of `cargo xtask experiment`.
pub fn main(e: Experiment) -> Result<(), String> {
    let (which, args) = match e {
        Experiment::Figures(a) => return figures(a),
        Experiment::Planners(a) => return planners(a),
        Experiment::TreeParticles(a) => return tree_particles(a),
        Experiment::Calibration { args } => return crate::calibration::main(&args),
        Experiment::Paper(a) => ("paper", a),
        Experiment::Vdptrack(a) => ("vdptrack", a),
        Experiment::Sda(a) => ("sda", a),
    };
    let RunArgs {
        quick,
        threads,
        fresh,
    } = args;
    // The Table 1 configs first (the paper's seven rows), then the controlled VDPTrack rows.
    let names: Vec<&str> = match (which, quick) {
        ("paper", false) => PAPER_CONFIGS.iter().map(|(n, _)| *n).collect(),
        ("paper", true) => vec!["vdptrack", "sda"],
        (one, _) => vec![one],
    };
    let load_at_start = load_average();
    let start = Instant::now();
    let mut done = Vec::new();
    for n in &names {
        let file = if quick {
            format!("{n}-quick.json")
        } else {
            format!("{n}.json")
        };
        let d = run_one(&root().join("configs").join(file), threads, fresh, None)?;
        let text = section(&d, threads);
        println!("{text}");
        std::fs::write(d.folder.join("comparison.md"), &text).map_err(|e| e.to_string())?;
        done.push((d, text));
    }
    let total = start.elapsed().as_secs_f64();
    if which == "paper" {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let table1: f64 = done
            .iter()
            .filter(|(d, _)| matches!(d.spec.name(), "vdptrack" | "sda"))
            .map(|(d, _)| d.wall_s)
            .sum();
        let mut s = format!(
            "# Results: the paper's Table 1\n\nGenerated by `cargo xtask experiment paper{}` on a \
             machine with {cores} cores (load average at the start: {}): the paper's seven rows \
             (`configs/vdptrack.json` and `configs/sda.json`, 50 runs per row) took {:.0} s \
             ({:.1} min); with the controlled VDPTrack rows, {:.0} s ({:.1} min) in total. \
             Numbers are mean (SEM); base reward is the discounted cumulative base reward with \
             the true states; steps to decide are averaged over the runs that decided; success \
             columns are percentages of all runs. The last column of each comparison is \
             (ours - paper) / sqrt(SEM_ours^2 + SEM_paper^2) for the base reward. A binomial \
             standard error of a success rate over 50 runs is up to 7 points.\n\n",
            if quick { " --quick" } else { "" },
            load_at_start,
            table1,
            table1 / 60.0,
            total,
            total / 60.0
        );
        for (_, text) in &done {
            s.push_str(text);
        }
        if quick {
            let path = root().join("results").join("paper-quick.md");
            std::fs::write(&path, s).map_err(|e| format!("{}: {e}", path.display()))?;
            eprintln!("xtask: wrote {}", path.display());
        } else {
            // Only the generated part: the hand-written reading of the rows, the figures and the
            // benchmark figures after the block stay.
            rewrite_block(
                &root().join("docs").join("experiments").join("results.md"),
                "paper",
                &s,
            )?;
        }
    }
    Ok(())
}
