//! The plot of a tune (`tune-KIND.svg`), hand-written SVG in the look of the experiment plots
//! (white ground, sans-serif, a legend on the right, the same colours): success in time (top)
//! and base reward (bottom) against `w` on a log axis, with the tried weights (rate or mean with
//! its standard error, runs beside it), the fits with their intervals, the target line and the
//! chosen weight.

use crate::report::{KindTune, Outcome, fmt_w};
use std::fmt::Write as _;

const BLUE: &str = "#1f77b4";
const RED: &str = "#d62728";
const GREEN: &str = "#2ca02c";
const WIDTH: f64 = 720.0;
const LEFT: f64 = 70.0;
const RIGHT: f64 = 180.0;
const PANEL_HEIGHT: f64 = 230.0;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// One plot area: `ln w` across, a linear value axis up, at vertical offset `top`.
struct Panel {
    top: f64,
    /// The weight range (smallest, largest).
    w: (f64, f64),
    y: (f64, f64),
}

impl Panel {
    fn px(&self, w: f64) -> f64 {
        let (a, b) = (self.w.0.ln(), self.w.1.ln());
        LEFT + (w.ln() - a) / (b - a) * (WIDTH - LEFT - RIGHT)
    }
    fn py(&self, v: f64) -> f64 {
        let v = v.clamp(self.y.0, self.y.1);
        self.top + PANEL_HEIGHT - (v - self.y.0) / (self.y.1 - self.y.0) * PANEL_HEIGHT
    }
    fn bottom(&self) -> f64 {
        self.top + PANEL_HEIGHT
    }

    /// The frame, value ticks with grid lines, weight ticks (1, 2, 5 per decade, or the range's
    /// ends when it spans less) and the axis labels.
    fn axes(&self, svg: &mut String, ylabel: &str, yticks: &[f64]) {
        let pw = WIDTH - LEFT - RIGHT;
        let _ = writeln!(
            svg,
            "<rect x=\"{LEFT}\" y=\"{}\" width=\"{pw}\" height=\"{PANEL_HEIGHT}\" fill=\"none\" stroke=\"black\"/>",
            self.top
        );
        for &t in yticks {
            let py = self.py(t);
            let _ = writeln!(
                svg,
                "<line x1=\"{}\" y1=\"{py:.2}\" x2=\"{}\" y2=\"{py:.2}\" stroke=\"#eee\"/><text x=\"{}\" y=\"{:.2}\" text-anchor=\"end\">{}</text>",
                LEFT,
                LEFT + pw,
                LEFT - 8.0,
                py + 4.0,
                fmt_value(t)
            );
        }
        for w in weight_ticks(self.w) {
            let px = self.px(w);
            let _ = writeln!(
                svg,
                "<line x1=\"{px:.2}\" y1=\"{b}\" x2=\"{px:.2}\" y2=\"{}\" stroke=\"black\"/><text x=\"{px:.2}\" y=\"{}\" text-anchor=\"middle\">{}</text>",
                self.bottom() + 5.0,
                self.bottom() + 18.0,
                fmt_w(w),
                b = self.bottom()
            );
        }
        let _ = writeln!(
            svg,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">w (log scale)</text>\n<text transform=\"translate(18 {}) rotate(-90)\" text-anchor=\"middle\">{}</text>",
            LEFT + pw / 2.0,
            self.bottom() + 34.0,
            self.top + PANEL_HEIGHT / 2.0,
            esc(ylabel)
        );
    }

    /// A line through `(w, value)` points.
    fn line(&self, svg: &mut String, pts: &[(f64, f64)], color: &str, dash: Option<&str>) {
        let d: String = pts
            .iter()
            .map(|(w, v)| format!("{:.2},{:.2} ", self.px(*w), self.py(*v)))
            .collect();
        let _ = writeln!(
            svg,
            "<polyline points=\"{d}\" fill=\"none\" stroke=\"{color}\" stroke-width=\"2\"{}/>",
            dash.map_or(String::new(), |p| format!(" stroke-dasharray=\"{p}\""))
        );
    }

    /// A shaded band between `low` and `high` over the weights.
    fn band(&self, svg: &mut String, pts: &[(f64, f64, f64)], color: &str) {
        let mut d = String::new();
        for (w, lo, _) in pts {
            let _ = write!(d, "{:.2},{:.2} ", self.px(*w), self.py(*lo));
        }
        for (w, _, hi) in pts.iter().rev() {
            let _ = write!(d, "{:.2},{:.2} ", self.px(*w), self.py(*hi));
        }
        let _ = writeln!(
            svg,
            "<polygon points=\"{d}\" fill=\"{color}\" fill-opacity=\"0.15\" stroke=\"none\"/>"
        );
    }

    /// A marker with a vertical error bar `value -/+ se` and a small label above it.
    fn marker(&self, svg: &mut String, w: f64, value: f64, se: f64, color: &str, label: &str) {
        let (px, py) = (self.px(w), self.py(value));
        let (lo, hi) = (self.py(value - se), self.py(value + se));
        let _ = writeln!(
            svg,
            "<line x1=\"{px:.2}\" y1=\"{lo:.2}\" x2=\"{px:.2}\" y2=\"{hi:.2}\" stroke=\"black\"/><circle cx=\"{px:.2}\" cy=\"{py:.2}\" r=\"4\" fill=\"{color}\"/><text x=\"{px:.2}\" y=\"{:.2}\" text-anchor=\"middle\" font-size=\"10\">{}</text>",
            hi - 4.0,
            esc(label)
        );
    }

    /// A vertical dashed line at `w` across the panel.
    fn vertical(&self, svg: &mut String, w: f64, color: &str) {
        let px = self.px(w);
        let _ = writeln!(
            svg,
            "<line x1=\"{px:.2}\" y1=\"{}\" x2=\"{px:.2}\" y2=\"{}\" stroke=\"{color}\" stroke-width=\"1.5\" stroke-dasharray=\"6 4\"/>",
            self.top,
            self.bottom()
        );
    }
}

/// Weight ticks: 1, 2 and 5 times the powers of ten inside the range (at most about 12), or the
/// two ends when none falls inside.
fn weight_ticks((lo, hi): (f64, f64)) -> Vec<f64> {
    let mut out = Vec::new();
    let mut decade = 10f64.powf(lo.log10().floor());
    while decade <= hi * (1.0 + 1e-9) && out.len() < 40 {
        for m in [1.0, 2.0, 5.0] {
            let w = m * decade;
            if w >= lo * (1.0 - 1e-9) && w <= hi * (1.0 + 1e-9) {
                out.push(w);
            }
        }
        decade *= 10.0;
    }
    if out.len() > 12 {
        out.retain(|w| (w.log10().fract()).abs() < 1e-9 || (w.log10().fract() - 1.0).abs() < 1e-9);
    }
    if out.len() < 2 {
        out = vec![lo, hi];
    }
    out
}

/// About five round values covering `[lo, hi]`.
fn value_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = (hi - lo).max(1e-12);
    let mag = 10f64.powf((span / 5.0).log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|s| span / s <= 6.0)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last.min(first + 12))
        .map(|k| k as f64 * step)
        .collect()
}

fn fmt_value(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

/// The plot of one kind's tune (`title` names the experiment).
pub fn tune_plot(title: &str, k: &KindTune) -> String {
    let s = &k.settings;
    let range = (s.min_weight, s.max_weight);
    let top = Panel {
        top: 40.0,
        w: range,
        y: (0.0, 1.0),
    };
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for c in &k.curve {
        lo = lo.min(c.base_reward.low);
        hi = hi.max(c.base_reward.high);
    }
    for t in k.tried.iter().map(|t| &t.summary) {
        lo = lo.min(t.base_reward_mean - t.base_reward_sem);
        hi = hi.max(t.base_reward_mean + t.base_reward_sem);
    }
    let pad = 0.08 * (hi - lo).max(1e-6 * lo.abs().max(hi.abs()).max(1.0));
    let bottom = Panel {
        top: top.bottom() + 70.0,
        w: range,
        y: (lo - pad, hi + pad),
    };
    let height = bottom.bottom() + 50.0;
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{WIDTH}\" height=\"{height}\" viewBox=\"0 0 {WIDTH} {height}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n<text x=\"{}\" y=\"22\" text-anchor=\"middle\" font-size=\"15\">{}</text>\n",
        LEFT + (WIDTH - LEFT - RIGHT) / 2.0,
        esc(&format!("{title}: choosing w for {}", k.kind))
    );
    top.axes(&mut svg, "success in time", &value_ticks(0.0, 1.0));
    bottom.axes(
        &mut svg,
        "discounted base reward",
        &value_ticks(bottom.y.0, bottom.y.1),
    );
    let succ: Vec<(f64, f64, f64)> = k
        .curve
        .iter()
        .map(|c| (c.weight, c.success.low, c.success.high))
        .collect();
    let base: Vec<(f64, f64, f64)> = k
        .curve
        .iter()
        .map(|c| (c.weight, c.base_reward.low, c.base_reward.high))
        .collect();
    top.band(&mut svg, &succ, BLUE);
    bottom.band(&mut svg, &base, BLUE);
    let fit = |f: fn(&crate::CurvePoint) -> f64| -> Vec<(f64, f64)> {
        k.curve.iter().map(|c| (c.weight, f(c))).collect()
    };
    top.line(&mut svg, &fit(|c| c.success.estimate), BLUE, None);
    bottom.line(&mut svg, &fit(|c| c.base_reward.estimate), BLUE, None);
    top.line(
        &mut svg,
        &[(s.min_weight, s.target), (s.max_weight, s.target)],
        "black",
        Some("6 4"),
    );
    for t in k.tried.iter().map(|t| &t.summary) {
        let n = t.runs.to_string();
        top.marker(
            &mut svg,
            t.weight,
            t.success_rate(),
            t.success_se(),
            RED,
            &n,
        );
        bottom.marker(
            &mut svg,
            t.weight,
            t.base_reward_mean,
            t.base_reward_sem,
            RED,
            &n,
        );
    }
    let (w, chosen) = match &k.outcome {
        Outcome::Chosen { choice } => (choice.weight, true),
        Outcome::NotReached { best } => (best.weight, false),
    };
    top.vertical(&mut svg, w, GREEN);
    bottom.vertical(&mut svg, w, GREEN);
    let mut legend = vec![
        (
            format!(
                "fit ({:.0} % band)",
                100.0 * (2.0 * crate::model::normal_cdf(s.z) - 1.0)
            ),
            BLUE,
        ),
        ("tried w (runs above)".to_string(), RED),
        (format!("target {} (dashed)", s.target), "black"),
        (
            format!(
                "{} w = {}",
                if chosen { "chosen" } else { "best found" },
                fmt_w(w)
            ),
            GREEN,
        ),
    ];
    let m = &k.success_model;
    if m.fitted_ceiling() {
        legend.insert(1, (format!("fit ceiling {:.2}", m.ceiling), BLUE));
    }
    if m.fitted_floor() {
        legend.insert(1, (format!("fit floor {:.2}", m.floor), BLUE));
    }
    let x = WIDTH - RIGHT + 12.0;
    for (i, (name, color)) in legend.iter().enumerate() {
        let y = top.top + 10.0 + 18.0 * i as f64;
        let _ = writeln!(
            svg,
            "<rect x=\"{x}\" y=\"{}\" width=\"12\" height=\"12\" fill=\"{color}\"/><text x=\"{}\" y=\"{y}\">{}</text>",
            y - 10.0,
            x + 18.0,
            esc(name)
        );
    }
    svg.push_str("</svg>\n");
    svg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weight_ticks_are_round_and_inside_the_range() {
        assert_eq!(
            weight_ticks((1.0, 1000.0)),
            vec![1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0]
        );
        assert_eq!(weight_ticks((3.0, 4.0)), vec![3.0, 4.0]);
        assert_eq!(
            value_ticks(0.0, 1.0),
            vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]
        );
    }
}
