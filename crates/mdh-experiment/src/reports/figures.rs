//! The panels of the paper's Figures 2 and 3, drawn from the runs of a weight sweep:
//!
//! * [`sweep_panel`] (Fig. 2 a, b, d, e): against `w`, for one hypothesis reward (and `w = 0`),
//!   each model's probability at the decision in the runs where it is the true one (markers with
//!   SEM bars), the `1 - eps` threshold (dashed), and the success rates in time (dots) and late
//!   (dash-dot);
//! * [`mean_probability_panel`] (Fig. 2 c, f): the mean probability of the true hypothesis
//!   against time at one weight, both rewards (and `w = 0`);
//! * [`mode_traces_panel`] (Fig. 3): every run's trace of each model's probability at one sweep
//!   point, split into its Alternative mode (full lines: the runs where the model is true) and
//!   its Null mode (dashed: the runs where it is not).
//!
//! And two panels for comparisons across experiments: [`grouped_bars_panel`]
//! (docs/experiments/planners.md), one group of bars per row (e.g. per reward), one bar per series
//! (e.g. per planner and time budget), each with its error bar; and [`lines_panel`]
//! (docs/experiments/vdptrack.md, the in-tree particle budget), one line with error bars per
//! series against a numeric setting.

use crate::record::RunRecord;
use crate::reports::plots::{COLORS, Chart, hypothesis_trace, mean_true_probability};
use crate::reports::results::MeanSem;
use crate::spec::Spec;
use mdh_core::HypothesisRewardKind;

/// The sweep points of `kind` (and the `none` point as `w = 0`), sorted by weight.
fn sweep_points(spec: &Spec, kind: HypothesisRewardKind) -> Vec<(f64, usize)> {
    let mut pts: Vec<(f64, usize)> = spec
        .points
        .iter()
        .filter(|p| p.reward == kind || p.reward == HypothesisRewardKind::None)
        .map(|p| (p.weight, p.index))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    pts
}

/// Fig. 2 (a, b, d, e): the sweep over `w` of one hypothesis reward.
pub fn sweep_panel(
    title: &str,
    spec: &Spec,
    records: &[RunRecord],
    kind: HypothesisRewardKind,
) -> String {
    let pts = sweep_points(spec, kind);
    let wmax = pts.iter().map(|p| p.0).fold(1.0, f64::max);
    let pad = 0.04 * wmax;
    let mut c = Chart::new(
        title,
        "weight w",
        "probability at decision / success rate",
        (-pad, wmax + pad),
        (0.0, 1.0),
    );
    let th = spec.rule.threshold();
    c.polyline(&[(-pad, th), (wmax + pad, th)], "black", 1.0, 1.0, true);
    let n = spec.hypotheses.max(1) as f64;
    let (mut in_time, mut late) = (Vec::new(), Vec::new());
    for &(w, point) in &pts {
        let rs: Vec<&RunRecord> = records.iter().filter(|r| r.point == point).collect();
        for h in 0..spec.hypotheses {
            let probs: Vec<f64> = rs
                .iter()
                .filter(|r| r.metrics.true_hypothesis == h)
                .filter_map(|r| r.metrics.probs_at_decision.as_ref().map(|p| p[h]))
                .collect();
            if probs.is_empty() {
                continue;
            }
            // Side by side around w, so the markers of the models do not hide each other.
            let x = w + pad * 0.6 * (h as f64 - (n - 1.0) / 2.0);
            let m = MeanSem::of(&probs);
            c.error_bar(x, &m);
            c.point(x, m.mean, COLORS[h % COLORS.len()], "");
        }
        if !rs.is_empty() {
            let frac = |f: &dyn Fn(&RunRecord) -> bool| {
                rs.iter().filter(|r| f(r)).count() as f64 / rs.len() as f64
            };
            in_time.push((w, frac(&|r| r.metrics.success_in_time)));
            late.push((w, frac(&|r| r.metrics.success_late)));
        }
    }
    for &(w, s) in &in_time {
        c.point(w, s, "black", "");
    }
    c.polyline_pattern(&late, "black", 1.5, 1.0, Some("8 3 2 3"));
    let mut legend: Vec<(String, &str)> = (0..spec.hypotheses)
        .map(|h| {
            (
                format!("H{} (true) at decision", h + 1),
                COLORS[h % COLORS.len()],
            )
        })
        .collect();
    legend.push(("success in time (dots)".into(), "black"));
    legend.push(("success late (dash-dot)".into(), "black"));
    c.legend(&legend);
    c.finish()
}

/// Fig. 2 (c, f): mean probability of the true hypothesis against time at weight `w`, for both
/// hypothesis rewards (and `w = 0` when the sweep has it).
pub fn mean_probability_panel(title: &str, spec: &Spec, records: &[RunRecord], w: f64) -> String {
    let wanted: Vec<(String, usize)> = spec
        .points
        .iter()
        .filter(|p| p.reward == HypothesisRewardKind::None || p.weight == w)
        .map(|p| (p.label(), p.index))
        .collect();
    let lines: Vec<(String, Vec<f64>)> = wanted
        .into_iter()
        .map(|(label, point)| (label, mean_true_probability(spec, records, point)))
        .collect();
    let tmax = lines
        .iter()
        .map(|(_, l)| l.len().saturating_sub(1))
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let mut c = Chart::new(title, "step t", "mean b_H[true]", (0.0, tmax), (0.0, 1.0));
    let th = spec.rule.threshold();
    c.polyline(&[(0.0, th), (tmax, th)], "black", 1.0, 1.0, true);
    let mut legend = Vec::new();
    for (k, (label, l)) in lines.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        let pts: Vec<(f64, f64)> = l.iter().enumerate().map(|(t, p)| (t as f64, *p)).collect();
        c.polyline(&pts, color, 2.0, 1.0, false);
        legend.push((label.clone(), color));
    }
    c.legend(&legend);
    c.finish()
}

/// Fig. 3: each model's probability trace in every run of sweep point `point`: full lines where
/// the model is the true one (its Alternative mode), dashed where it is not (its Null mode).
pub fn mode_traces_panel(title: &str, spec: &Spec, records: &[RunRecord], point: usize) -> String {
    let rs: Vec<&RunRecord> = records
        .iter()
        .filter(|r| r.point == point && !r.trace.is_empty())
        .collect();
    let tmax = rs.iter().map(|r| r.trace.len()).max().unwrap_or(1) as f64;
    let mut c = Chart::new(title, "step t", "b_H", (0.0, tmax), (0.0, 1.0));
    for r in &rs {
        for h in 0..spec.hypotheses {
            let pts = hypothesis_trace(spec, r, h);
            let alternative = h == r.metrics.true_hypothesis;
            let color = COLORS[h % COLORS.len()];
            c.polyline(
                &pts,
                color,
                1.0,
                if alternative { 0.7 } else { 0.4 },
                !alternative,
            );
        }
    }
    let th = spec.rule.threshold();
    c.polyline(&[(0.0, th), (tmax, th)], "black", 1.0, 1.0, true);
    let mut legend: Vec<(String, &str)> = (0..spec.hypotheses)
        .map(|h| (format!("H{}", h + 1), COLORS[h % COLORS.len()]))
        .collect();
    legend.push(("full: Alternative (true)".into(), "black"));
    legend.push(("dashed: Null (not true)".into(), "black"));
    c.legend(&legend);
    c.finish()
}

/// One series of [`grouped_bars_panel`]: its legend label and one value per group (`None`: no
/// bar in that group).
pub struct BarSeries {
    /// Legend label, e.g. `DPW 0.1 s`.
    pub label: String,
    /// One value (mean and its standard error) per group.
    pub values: Vec<Option<MeanSem>>,
    /// Fill colour (an SVG colour); `None` takes the next of the default palette.
    pub color: Option<String>,
}

/// Grouped bars with error bars: group `g` (labelled `groups[g]` under the axis) holds one bar
/// per series, side by side in the series' colour. The value axis starts at 0 when every value
/// is positive and otherwise spans the values and their error bars.
pub fn grouped_bars_panel(
    title: &str,
    ylabel: &str,
    groups: &[String],
    series: &[BarSeries],
) -> String {
    let values = series.iter().flat_map(|s| s.values.iter().flatten());
    let (lo, hi) = values.fold((0.0f64, 0.0f64), |(lo, hi), m| {
        (lo.min(m.mean - m.sem), hi.max(m.mean + m.sem))
    });
    let span = (hi - lo).max(1e-9);
    let (lo, hi) = (
        if lo < 0.0 { lo - 0.05 * span } else { 0.0 },
        hi + 0.08 * span,
    );
    let n = groups.len().max(1) as f64;
    let mut c = Chart::categorical(title, ylabel, (-0.5, n - 0.5), (lo, hi));
    let k = series.len().max(1) as f64;
    let width = 0.8 / k;
    let colors: Vec<String> = series
        .iter()
        .enumerate()
        .map(|(i, s)| {
            s.color
                .clone()
                .unwrap_or_else(|| COLORS[i % COLORS.len()].to_string())
        })
        .collect();
    for (i, (s, color)) in series.iter().zip(&colors).enumerate() {
        for (g, v) in s.values.iter().enumerate() {
            let Some(m) = v else { continue };
            let x0 = g as f64 - 0.4 + width * i as f64;
            c.bar_from(x0, x0 + width * 0.9, 0.0, m.mean, color);
            c.error_bar(x0 + width * 0.45, m);
        }
    }
    for (g, label) in groups.iter().enumerate() {
        c.label_below(g as f64, label);
    }
    let legend: Vec<(String, &str)> = series
        .iter()
        .zip(&colors)
        .map(|(s, c)| (s.label.clone(), c.as_str()))
        .collect();
    c.legend(&legend);
    c.finish()
}

/// One series of [`lines_panel`]: its legend label and its points `(x, value)`.
pub struct LineSeries {
    /// Legend label.
    pub label: String,
    /// The points, in x order; each value with its standard error.
    pub points: Vec<(f64, MeanSem)>,
    /// Dashed instead of solid.
    pub dashed: bool,
}

/// Lines with markers and error bars against a numeric setting (e.g. particles per tree node),
/// one per series; the x axis spans the points, the y axis `y` (or the values when `None`).
pub fn lines_panel(
    title: &str,
    xlabel: &str,
    ylabel: &str,
    y: Option<(f64, f64)>,
    series: &[LineSeries],
) -> String {
    let all = || series.iter().flat_map(|s| s.points.iter());
    let (x0, x1) = all().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (x, _)| {
        (a.min(*x), b.max(*x))
    });
    let (x0, x1) = if x0.is_finite() { (x0, x1) } else { (0.0, 1.0) };
    let pad = 0.04 * (x1 - x0).max(1e-9);
    let y = y.unwrap_or_else(|| {
        let (lo, hi) = all().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (_, m)| {
            (a.min(m.mean - m.sem), b.max(m.mean + m.sem))
        });
        if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) }
    });
    let mut c = Chart::new(title, xlabel, ylabel, (x0 - pad, x1 + pad), y);
    let mut legend = Vec::new();
    for (i, s) in series.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let pts: Vec<(f64, f64)> = s.points.iter().map(|(x, m)| (*x, m.mean)).collect();
        c.polyline(&pts, color, 2.0, 1.0, s.dashed);
        for (x, m) in &s.points {
            c.error_bar(*x, m);
            c.point(*x, m.mean, color, "");
        }
        legend.push((s.label.clone(), color));
    }
    c.legend(&legend);
    c.finish()
}

/// The sweep panels of any experiment, written into `out`: per hypothesis reward kind in the
/// sweep, its sweep over `w` (`sweep-KIND.svg`, Fig. 2 a, b); per positive weight, the mean
/// probability of the true hypothesis against time (`mean-probability-w=W.svg`, Fig. 2 c); per
/// sweep point, its runs' `b_H` traces by mode (`modes-P.svg`, Fig. 3). The last two need the
/// runs' traces (`record_trace`). Returns the paths written.
pub fn write_figures(
    spec: &Spec,
    records: &[RunRecord],
    out: &std::path::Path,
) -> Result<Vec<std::path::PathBuf>, crate::error::ExperimentError> {
    use mdh_core::HypothesisRewardKind as K;
    std::fs::create_dir_all(out).map_err(|e| crate::error::ExperimentError::io(out, e))?;
    let name = &spec.config.name;
    let mut panels: Vec<(String, String)> = Vec::new();
    for kind in [K::ResolutionTime, K::NegativeEntropy] {
        if spec.points.iter().any(|p| p.reward == kind) {
            panels.push((
                format!("sweep-{kind}.svg"),
                sweep_panel(
                    &format!(
                        "{name}: {kind} reward, sweep over w ({} runs per w)",
                        spec.runs()
                    ),
                    spec,
                    records,
                    kind,
                ),
            ));
        }
    }
    if records.iter().any(|r| !r.trace.is_empty()) {
        let mut weights: Vec<f64> = spec
            .points
            .iter()
            .filter(|p| p.reward != K::None)
            .map(|p| p.weight)
            .collect();
        weights.sort_by(f64::total_cmp);
        weights.dedup();
        for w in weights {
            panels.push((
                format!("mean-probability-w={w}.svg"),
                mean_probability_panel(
                    &format!("{name}: mean probability of the true hypothesis, w = {w}"),
                    spec,
                    records,
                    w,
                ),
            ));
        }
        for p in &spec.points {
            panels.push((
                format!("modes-{}.svg", p.index),
                mode_traces_panel(
                    &format!("{name}: b_H traces, {}", p.label()),
                    spec,
                    records,
                    p.index,
                ),
            ));
        }
    }
    crate::files::write_all(
        panels
            .into_iter()
            .map(|(f, svg)| (out.join(f), svg))
            .collect(),
    )
}

/// One experiment of a comparison: its config's name and its summary rows.
pub struct Compared {
    /// The experiment's name (its config's `name`).
    pub name: String,
    /// Its summary rows, one per sweep point.
    pub rows: Vec<crate::reports::results::SummaryRow>,
}

/// `compare.md`, `compare.csv`, `compare-success.svg` and `compare-base-reward.svg` in `out`: one
/// table with a row per (experiment, sweep point), labelled by the experiment's name, and two
/// grouped-bar panels (a group per sweep point label, a bar per experiment), for
/// filter-against-filter or planner-against-baseline studies; `paired` rows
/// ([`crate::reports::results::paired_between`]) are added to `compare.md` as a table of their
/// own, and so is each later experiment's [`crate::reports::results::agreement`] with the first.
/// Returns the paths written.
pub fn write_comparison(
    experiments: &[Compared],
    paired: &[crate::reports::results::PairedRow],
    out: &std::path::Path,
) -> Result<Vec<std::path::PathBuf>, crate::error::ExperimentError> {
    std::fs::create_dir_all(out).map_err(|e| crate::error::ExperimentError::io(out, e))?;
    let labelled: Vec<crate::reports::results::SummaryRow> = experiments
        .iter()
        .flat_map(|e| {
            e.rows.iter().map(|r| crate::reports::results::SummaryRow {
                label: format!("{}: {}", e.name, r.label),
                ..r.clone()
            })
        })
        .collect();
    let mut md = format!(
        "# Comparison of {}\n\n{}",
        experiments
            .iter()
            .map(|e| format!("`{}`", e.name))
            .collect::<Vec<_>>()
            .join(", "),
        crate::reports::results::table(&labelled)
    );
    if !paired.is_empty() {
        md.push_str(
            "\nPaired on shared seeds: each later experiment minus the first, per sweep point, run \
             by run over the runs with the same index and seed, mean (SEM):\n\n",
        );
        md.push_str(&crate::reports::results::paired_table(paired));
    }
    if let Some((first, later)) = experiments.split_first() {
        let rows: Vec<_> = later
            .iter()
            .flat_map(|e| {
                crate::reports::results::agreement((&first.name, &first.rows), (&e.name, &e.rows))
            })
            .collect();
        if !rows.is_empty() {
            md.push_str(
                "\nAgreement: each later experiment's row minus the first's of the same label, in \
                 combined standard errors, (later - first) / sqrt(SE_first^2 + SE_later^2) (success \
                 rates with binomial SEs); |z| <= 2 on every metric is agreement within 2 combined \
                 SEs:\n\n",
            );
            md.push_str(&crate::reports::results::agreement_table(&rows));
        }
    }
    // The groups: every sweep point label, in the order first met.
    let mut groups: Vec<String> = Vec::new();
    for r in experiments.iter().flat_map(|e| &e.rows) {
        if !groups.contains(&r.label) {
            groups.push(r.label.clone());
        }
    }
    let bars = |f: &dyn Fn(&crate::reports::results::SummaryRow) -> MeanSem| -> Vec<BarSeries> {
        experiments
            .iter()
            .map(|e| BarSeries {
                label: e.name.clone(),
                values: groups
                    .iter()
                    .map(|g| e.rows.iter().find(|r| &r.label == g).map(f))
                    .collect(),
                color: None,
            })
            .collect()
    };
    let files = [
        ("compare.md".to_string(), md),
        (
            "compare.csv".to_string(),
            crate::reports::results::to_csv(&labelled)?,
        ),
        (
            "compare-success.svg".to_string(),
            grouped_bars_panel(
                "success in time (binomial SE)",
                "success in time %",
                &groups,
                &bars(&crate::reports::results::success_in_time),
            ),
        ),
        (
            "compare-base-reward.svg".to_string(),
            grouped_bars_panel(
                "base reward (SEM)",
                "discounted base reward",
                &groups,
                &bars(&|r| r.base_reward),
            ),
        ),
    ];
    crate::files::write_all(
        files
            .into_iter()
            .map(|(f, text)| (out.join(f), text))
            .collect(),
    )
}
