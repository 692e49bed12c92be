//! Hand-written SVG plots of an experiment (no font or system library needed):
//!
//! 1. `decision.svg`: per sweep point, the probability of the true hypothesis and of the others
//!    at decision time (mean and SEM), the `1 - eps` threshold, and the success rates in time and
//!    late (the paper's Fig. 2 a, b, d, e);
//! 2. `true_probability.svg`: mean `b_H[true]` against time, one line per sweep point (Fig. 2 c, f);
//! 3. `traces-P.svg`: every run's `b_H` traces at sweep point `P`, the true hypothesis against the
//!    others (Fig. 3);
//! 4. `tradeoff.svg`: base reward against success in time, one point per sweep point: how a user
//!    picks `w`.

use crate::record::RunRecord;
use crate::reports::results::{MeanSem, SummaryRow};
use crate::spec::Spec;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub(crate) const COLORS: &[&str] = &[
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf",
];

/// A plot area with linear axes, writing SVG elements into a string.
pub(crate) struct Chart {
    svg: String,
    w: f64,
    h: f64,
    left: f64,
    right: f64,
    top: f64,
    bottom: f64,
    x: (f64, f64),
    y: (f64, f64),
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// About five round tick values covering `[lo, hi]` (at most [`MAX_TICKS`], whatever the range:
/// a span below the values' precision gets ticks a relative step apart).
fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) {
        return Vec::new();
    }
    let span = (hi - lo)
        .abs()
        .max(1e-12)
        .max(1e-9 * lo.abs().max(hi.abs()));
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| span / s <= 6.0)
        .unwrap_or(10.0 * mag);
    let mut v = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while v <= hi + 1e-9 * span && out.len() < MAX_TICKS {
        out.push(if v.abs() < 1e-12 * span { 0.0 } else { v });
        v += step;
    }
    out
}

/// Room below the plot area for tick labels and the axis label, in px.
const BOTTOM: f64 = 55.0;

/// Room below the plot area for slanted category labels (about 17 characters), in px.
const SLANTED_BOTTOM: f64 = 95.0;

/// A sweep point's label, shortened for a crowded axis (`res. time w=50`).
pub(crate) fn short_label(label: &str) -> String {
    label.replace("resolution_time", "res. time")
}

/// The most ticks an axis gets.
const MAX_TICKS: usize = 12;

fn fmt_tick(v: f64) -> String {
    if v.fract().abs() < 1e-9 {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

impl Chart {
    pub(crate) fn new(
        title: &str,
        xlabel: &str,
        ylabel: &str,
        x: (f64, f64),
        y: (f64, f64),
    ) -> Self {
        Self::build(title, xlabel, ylabel, x, y, true, BOTTOM)
    }
    /// A chart whose x axis is categorical: no numeric x ticks (label the categories with
    /// [`Chart::label_below`]).
    pub(crate) fn categorical(title: &str, ylabel: &str, x: (f64, f64), y: (f64, f64)) -> Self {
        Self::build(title, "", ylabel, x, y, false, BOTTOM)
    }
    /// A categorical chart with room below the axis for slanted category labels
    /// ([`Chart::slanted_label_below`]), so that many long labels do not run into each other.
    pub(crate) fn categorical_slanted(
        title: &str,
        ylabel: &str,
        x: (f64, f64),
        y: (f64, f64),
    ) -> Self {
        Self::build(title, "", ylabel, x, y, false, SLANTED_BOTTOM)
    }
    fn build(
        title: &str,
        xlabel: &str,
        ylabel: &str,
        x: (f64, f64),
        y: (f64, f64),
        x_ticks: bool,
        bottom: f64,
    ) -> Self {
        // A degenerate range gets ends 1 (or a millionth of the values, if larger) apart.
        let pad = |(a, b): (f64, f64)| {
            let size = a.abs().max(b.abs());
            if (b - a).abs() < 1e-12 || (b - a).abs() <= 1e-9 * size {
                let d = 1f64.max(1e-6 * size);
                (a - d, b + d)
            } else {
                (a, b)
            }
        };
        let mut c = Self {
            svg: String::new(),
            w: 720.0,
            h: 385.0 + bottom,
            left: 70.0,
            right: 180.0,
            top: 40.0,
            bottom,
            x: pad(x),
            y: pad(y),
        };
        let _ = write!(
            c.svg,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" \
             font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
             <text x=\"{tx}\" y=\"22\" text-anchor=\"middle\" font-size=\"15\">{title}</text>\n",
            w = c.w,
            h = c.h,
            tx = c.left + c.pw() / 2.0,
            title = esc(title)
        );
        let (x0, y0, x1, y1) = (c.left, c.top + c.ph(), c.left + c.pw(), c.top);
        let _ = writeln!(
            c.svg,
            "<rect x=\"{x0}\" y=\"{y1}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"black\"/>",
            c.pw(),
            c.ph()
        );
        for t in ticks(c.x.0, c.x.1).into_iter().filter(|_| x_ticks) {
            let px = c.px(t);
            let _ = writeln!(
                c.svg,
                "<line x1=\"{px}\" y1=\"{y0}\" x2=\"{px}\" y2=\"{}\" stroke=\"black\"/><text x=\"{px}\" y=\"{}\" text-anchor=\"middle\">{}</text>",
                y0 + 5.0,
                y0 + 18.0,
                fmt_tick(t)
            );
        }
        for t in ticks(c.y.0, c.y.1) {
            let py = c.py(t);
            let _ = writeln!(
                c.svg,
                "<line x1=\"{}\" y1=\"{py}\" x2=\"{x0}\" y2=\"{py}\" stroke=\"black\"/><line x1=\"{x0}\" y1=\"{py}\" x2=\"{x1}\" y2=\"{py}\" stroke=\"#eee\"/><text x=\"{}\" y=\"{}\" text-anchor=\"end\">{}</text>",
                x0 - 5.0,
                x0 - 8.0,
                py + 4.0,
                fmt_tick(t)
            );
        }
        let _ = writeln!(
            c.svg,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n<text transform=\"translate(18 {}) rotate(-90)\" text-anchor=\"middle\">{}</text>",
            c.left + c.pw() / 2.0,
            c.h - 12.0,
            esc(xlabel),
            c.top + c.ph() / 2.0,
            esc(ylabel)
        );
        c
    }
    fn pw(&self) -> f64 {
        self.w - self.left - self.right
    }
    fn ph(&self) -> f64 {
        self.h - self.top - self.bottom
    }
    fn px(&self, x: f64) -> f64 {
        self.left + (x - self.x.0) / (self.x.1 - self.x.0) * self.pw()
    }
    fn py(&self, y: f64) -> f64 {
        self.top + self.ph() - (y - self.y.0) / (self.y.1 - self.y.0) * self.ph()
    }
    pub(crate) fn polyline(
        &mut self,
        pts: &[(f64, f64)],
        color: &str,
        width: f64,
        opacity: f64,
        dash: bool,
    ) {
        self.polyline_pattern(pts, color, width, opacity, dash.then_some("6 4"));
    }
    /// A polyline with an SVG dash pattern (`None`: solid; `"6 3 1 3"`: dash-dot).
    pub(crate) fn polyline_pattern(
        &mut self,
        pts: &[(f64, f64)],
        color: &str,
        width: f64,
        opacity: f64,
        pattern: Option<&str>,
    ) {
        let mut d = String::new();
        for (x, y) in pts {
            let _ = write!(d, "{:.2},{:.2} ", self.px(*x), self.py(*y));
        }
        let _ = writeln!(
            self.svg,
            "<polyline points=\"{d}\" fill=\"none\" stroke=\"{color}\" stroke-width=\"{width}\" stroke-opacity=\"{opacity}\"{}/>",
            pattern.map_or(String::new(), |p| format!(" stroke-dasharray=\"{p}\""))
        );
    }
    fn bar(&mut self, x0: f64, x1: f64, y: f64, color: &str) {
        self.bar_from(x0, x1, self.y.0.max(0.0), y, color);
    }
    /// A bar between the values `from` and `to` (either order), clipped to the value axis.
    pub(crate) fn bar_from(&mut self, x0: f64, x1: f64, from: f64, to: f64, color: &str) {
        let clip = |v: f64| v.clamp(self.y.0, self.y.1);
        let (a, b) = (self.px(x0), self.px(x1));
        let (p, q) = (self.py(clip(from)), self.py(clip(to)));
        let _ = writeln!(
            self.svg,
            "<rect x=\"{a:.2}\" y=\"{:.2}\" width=\"{:.2}\" height=\"{:.2}\" fill=\"{color}\"/>",
            p.min(q),
            b - a,
            (p - q).abs()
        );
    }
    /// A category label under the x axis at `x`.
    pub(crate) fn label_below(&mut self, x: f64, s: &str) {
        let _ = writeln!(
            self.svg,
            "<text x=\"{:.2}\" y=\"{:.2}\" text-anchor=\"middle\" font-size=\"11\">{}</text>",
            self.px(x),
            self.top + self.ph() + 32.0,
            esc(s)
        );
    }
    /// A category label under the axis, slanted at 40 degrees and ending under `x`, so that labels
    /// of neighbouring categories do not overlap however many there are (up to one per 14 px).
    pub(crate) fn slanted_label_below(&mut self, x: f64, s: &str) {
        let (px, py) = (self.px(x), self.top + self.ph() + 14.0);
        let _ = writeln!(
            self.svg,
            "<text x=\"{px:.2}\" y=\"{py:.2}\" text-anchor=\"end\" font-size=\"11\" \
             transform=\"rotate(-40 {px:.2} {py:.2})\">{}</text>",
            esc(s)
        );
    }
    pub(crate) fn error_bar(&mut self, x: f64, m: &MeanSem) {
        let (px, lo, hi) = (self.px(x), self.py(m.mean - m.sem), self.py(m.mean + m.sem));
        let _ = writeln!(
            self.svg,
            "<line x1=\"{px:.2}\" y1=\"{lo:.2}\" x2=\"{px:.2}\" y2=\"{hi:.2}\" stroke=\"black\"/>\
             <line x1=\"{:.2}\" y1=\"{lo:.2}\" x2=\"{:.2}\" y2=\"{lo:.2}\" stroke=\"black\"/>\
             <line x1=\"{:.2}\" y1=\"{hi:.2}\" x2=\"{:.2}\" y2=\"{hi:.2}\" stroke=\"black\"/>",
            px - 3.0,
            px + 3.0,
            px - 3.0,
            px + 3.0
        );
    }
    /// A marker with a label beside it: to its right, or to its left near the plot's right edge,
    /// so that the label stays out of the legend.
    pub(crate) fn point(&mut self, x: f64, y: f64, color: &str, label: &str) {
        let (px, py) = (self.px(x), self.py(y));
        // The start-anchored form is the one the figures in docs/ were drawn with.
        let anchor = if !label.is_empty() && px > self.left + 0.85 * self.pw() {
            " text-anchor=\"end\""
        } else {
            ""
        };
        let lx = if anchor.is_empty() {
            px + 7.0
        } else {
            px - 7.0
        };
        let _ = writeln!(
            self.svg,
            "<circle cx=\"{px:.2}\" cy=\"{py:.2}\" r=\"5\" fill=\"{color}\"/><text x=\"{lx:.2}\" y=\"{:.2}\"{anchor}>{}</text>",
            py - 7.0,
            esc(label)
        );
    }
    pub(crate) fn text_at(&mut self, x: f64, y: f64, s: &str, anchor: &str) {
        let _ = writeln!(
            self.svg,
            "<text x=\"{:.2}\" y=\"{:.2}\" text-anchor=\"{anchor}\" font-size=\"11\">{}</text>",
            self.px(x),
            self.py(y),
            esc(s)
        );
    }
    pub(crate) fn legend(&mut self, items: &[(String, &str)]) {
        let x = self.w - self.right + 12.0;
        for (i, (name, color)) in items.iter().enumerate() {
            let y = self.top + 10.0 + 18.0 * i as f64;
            let _ = writeln!(
                self.svg,
                "<rect x=\"{x}\" y=\"{}\" width=\"12\" height=\"12\" fill=\"{color}\"/><text x=\"{}\" y=\"{}\">{}</text>",
                y - 10.0,
                x + 18.0,
                y,
                esc(name)
            );
        }
    }
    pub(crate) fn finish(mut self) -> String {
        self.svg.push_str("</svg>\n");
        self.svg
    }
}

/// `b_H[h]` against the step of one run: the prior at 0, then after each step's update.
pub(crate) fn hypothesis_trace(spec: &Spec, r: &RunRecord, h: usize) -> Vec<(f64, f64)> {
    let mut pts = vec![(0.0, spec.prior[h])];
    pts.extend(
        r.trace
            .iter()
            .enumerate()
            .map(|(t, s)| ((t + 1) as f64, s.hypothesis_probs[h])),
    );
    pts
}

fn true_prob(r: &RunRecord, probs: &[f64]) -> f64 {
    probs.get(r.metrics.true_hypothesis).copied().unwrap_or(0.0)
}

/// Plot 1: probabilities at decision time and success rates, per sweep point.
pub fn decision_plot(spec: &Spec, rows: &[SummaryRow], records: &[RunRecord]) -> String {
    let n = rows.len() as f64;
    let mut c = Chart::categorical_slanted(
        &format!(
            "{}: hypothesis probabilities at decision, success rates",
            spec.config.name
        ),
        "probability / success rate",
        (-0.5, n - 0.5),
        (0.0, 1.0),
    );
    let items = [
        "P(true) at decision",
        "P(others) at decision",
        "success in time",
        "success late",
    ];
    for (k, row) in rows.iter().enumerate() {
        let rs: Vec<_> = records.iter().filter(|r| r.point == row.point).collect();
        let pt: Vec<f64> = rs
            .iter()
            .filter_map(|r| {
                r.metrics
                    .probs_at_decision
                    .as_ref()
                    .map(|p| true_prob(r, p))
            })
            .collect();
        let po: Vec<f64> = rs
            .iter()
            .filter_map(|r| {
                r.metrics
                    .probs_at_decision
                    .as_ref()
                    .map(|p| 1.0 - true_prob(r, p))
            })
            .collect();
        let vals = [
            MeanSem::of(&pt),
            MeanSem::of(&po),
            MeanSem {
                mean: row.success_in_time_pct / 100.0,
                sem: 0.0,
                n: 0,
            },
            MeanSem {
                mean: row.success_late_pct / 100.0,
                sem: 0.0,
                n: 0,
            },
        ];
        let x = k as f64;
        for (j, v) in vals.iter().enumerate() {
            let x0 = x - 0.4 + 0.2 * j as f64;
            c.bar(x0 + 0.02, x0 + 0.18, v.mean, COLORS[j]);
            if j < 2 && v.n > 1 {
                c.error_bar(x0 + 0.1, v);
            }
        }
        c.slanted_label_below(x + 0.15, &short_label(&row.label));
    }
    let th = spec.rule.threshold();
    c.polyline(&[(-0.5, th), (n - 0.5, th)], "black", 1.5, 1.0, true);
    // The threshold is named in the legend: a label on the line ran into the bars.
    let legend: Vec<(String, &str)> = items
        .iter()
        .zip(COLORS)
        .map(|(s, c)| (s.to_string(), *c))
        .chain([(format!("1 - eps = {th} (dashed)"), "black")])
        .collect();
    c.legend(&legend);
    c.finish()
}

/// The mean `b_H[true]` at each step `0..=max_t` of the runs of one point (the prior at 0; a run
/// that ended early keeps its last value).
pub fn mean_true_probability(spec: &Spec, records: &[RunRecord], point: usize) -> Vec<f64> {
    let rs: Vec<_> = records
        .iter()
        .filter(|r| r.point == point && !r.trace.is_empty())
        .collect();
    let len = rs.iter().map(|r| r.trace.len()).max().unwrap_or(0);
    (0..=len)
        .map(|t| {
            let s: f64 = rs
                .iter()
                .map(|r| {
                    if t == 0 {
                        spec.prior[r.metrics.true_hypothesis]
                    } else {
                        let step = &r.trace[(t - 1).min(r.trace.len() - 1)];
                        true_prob(r, &step.hypothesis_probs)
                    }
                })
                .sum();
            if rs.is_empty() {
                0.0
            } else {
                s / rs.len() as f64
            }
        })
        .collect()
}

/// Plot 2: mean probability of the true hypothesis against time, one line per sweep point.
pub fn true_probability_plot(spec: &Spec, rows: &[SummaryRow], records: &[RunRecord]) -> String {
    let lines: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| mean_true_probability(spec, records, r.point))
        .collect();
    let tmax = lines
        .iter()
        .map(|l| l.len().saturating_sub(1))
        .max()
        .unwrap_or(1) as f64;
    let mut c = Chart::new(
        &format!(
            "{}: mean probability of the true hypothesis",
            spec.config.name
        ),
        "step t",
        "mean b_H[true]",
        (0.0, tmax.max(1.0)),
        (0.0, 1.0),
    );
    let th = spec.rule.threshold();
    c.polyline(&[(0.0, th), (tmax, th)], "black", 1.0, 1.0, true);
    let tau = spec.rule.tau() as f64;
    if tau <= tmax {
        c.polyline(&[(tau, 0.0), (tau, 1.0)], "#888", 1.0, 1.0, true);
        c.text_at(tau, 0.03, "tau", "start");
    }
    let mut legend = Vec::new();
    for (k, (row, l)) in rows.iter().zip(&lines).enumerate() {
        let color = COLORS[k % COLORS.len()];
        let pts: Vec<(f64, f64)> = l.iter().enumerate().map(|(t, p)| (t as f64, *p)).collect();
        c.polyline(&pts, color, 2.0, 1.0, false);
        legend.push((row.label.clone(), color));
    }
    c.legend(&legend);
    c.finish()
}

/// Plot 3: every run's `b_H` traces at one sweep point, true hypothesis (blue) against the others
/// (red).
pub fn traces_plot(spec: &Spec, row: &SummaryRow, records: &[RunRecord]) -> String {
    let rs: Vec<_> = records
        .iter()
        .filter(|r| r.point == row.point && !r.trace.is_empty())
        .collect();
    let tmax = rs.iter().map(|r| r.trace.len()).max().unwrap_or(1) as f64;
    let mut c = Chart::new(
        &format!("{}: b_H traces, {}", spec.config.name, row.label),
        "step t",
        "b_H",
        (0.0, tmax),
        (0.0, 1.0),
    );
    for r in &rs {
        for h in 0..spec.hypotheses {
            let pts = hypothesis_trace(spec, r, h);
            let (color, op) = if h == r.metrics.true_hypothesis {
                (COLORS[0], 0.6)
            } else {
                (COLORS[1], 0.3)
            };
            c.polyline(&pts, color, 1.0, op, false);
        }
    }
    let th = spec.rule.threshold();
    c.polyline(&[(0.0, th), (tmax, th)], "black", 1.0, 1.0, true);
    c.legend(&[
        ("true hypothesis".into(), COLORS[0]),
        ("other hypotheses".into(), COLORS[1]),
    ]);
    c.finish()
}

/// Plot 4: base reward (mean, SEM) against success in time, one point per sweep point.
pub fn tradeoff_plot(spec: &Spec, rows: &[SummaryRow]) -> String {
    let lo = rows
        .iter()
        .map(|r| r.base_reward.mean - r.base_reward.sem)
        .fold(f64::INFINITY, f64::min);
    let hi = rows
        .iter()
        .map(|r| r.base_reward.mean + r.base_reward.sem)
        .fold(f64::NEG_INFINITY, f64::max);
    // Relative to the values too: a span of 0 at 1e17 must still give two distinct ends.
    let pad = 0.1 * (hi - lo).max(1e-6).max(1e-6 * lo.abs().max(hi.abs()));
    let mut c = Chart::new(
        &format!("{}: base reward against success in time", spec.config.name),
        "success in time %",
        "discounted base reward",
        (0.0, 100.0),
        (lo - pad, hi + pad),
    );
    // Each point is marked by its sweep point index, and the legend says which is which: long
    // labels beside the points ran into each other and into the legend.
    let mut legend = Vec::new();
    for (k, r) in rows.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        c.error_bar(r.success_in_time_pct, &r.base_reward);
        c.point(
            r.success_in_time_pct,
            r.base_reward.mean,
            color,
            &r.point.to_string(),
        );
        legend.push((format!("{}: {}", r.point, short_label(&r.label)), color));
    }
    c.legend(&legend);
    c.finish()
}

/// Writes all plots into `folder` and returns their paths.
pub fn write_plots(
    folder: &Path,
    spec: &Spec,
    rows: &[SummaryRow],
    records: &[RunRecord],
) -> Result<Vec<PathBuf>, crate::error::ExperimentError> {
    let mut out = vec![
        (
            folder.join("decision.svg"),
            decision_plot(spec, rows, records),
        ),
        (folder.join("tradeoff.svg"), tradeoff_plot(spec, rows)),
    ];
    if records.iter().any(|r| !r.trace.is_empty()) {
        out.push((
            folder.join("true_probability.svg"),
            true_probability_plot(spec, rows, records),
        ));
        for row in rows {
            out.push((
                folder.join(format!("traces-{}.svg", row.point)),
                traces_plot(spec, row, records),
            ));
        }
    }
    crate::files::write_all(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(
            ticks(0.0, 1.0),
            vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]
        );
        let t = ticks(-3.0, 47.0);
        assert_eq!(t.first(), Some(&0.0));
        assert!(t.windows(2).all(|w| (w[1] - w[0] - 10.0).abs() < 1e-9));
        assert_eq!(fmt_tick(0.6000000000000001), "0.6");
        assert_eq!(fmt_tick(40.0), "40");
        // A span below the values' precision (every base reward equal at 1e17) looped forever:
        // the step was lost in rounding.
        for (lo, hi) in [
            (1e17, 1e17),
            (1e17, 1e17 + 16.0),
            (-1e300, 1e300),
            (5.0, 5.0),
        ] {
            let t = ticks(lo, hi);
            assert!(t.len() <= MAX_TICKS, "{lo} {hi}: {} ticks", t.len());
            assert!(t.iter().all(|v| v.is_finite()), "{lo} {hi}: {t:?}");
        }
        assert!(ticks(f64::NAN, 1.0).is_empty());
    }

    #[test]
    fn chart_maps_the_corners() {
        let c = Chart::new("t", "x", "y", (0.0, 10.0), (0.0, 1.0));
        assert_eq!(c.px(0.0), c.left);
        assert_eq!(c.px(10.0), c.w - c.right);
        assert_eq!(c.py(0.0), c.h - c.bottom);
        assert_eq!(c.py(1.0), c.top);
        assert!(esc("a<b&c").contains("&lt;") && esc("a<b&c").contains("&amp;"));
    }
}
