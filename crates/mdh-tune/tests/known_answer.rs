//! The tuner against synthetic evaluators with known curves (see each test for what it checks).

use mdh_tune::synthetic::Synthetic;
use mdh_tune::{KindTune, Outcome, TuneSettings, tune};

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// The smallest w in `[lo, hi]` with `p(w) >= target`, by bisection on `ln w` between `lo` and a
/// point known to be feasible (`p` rises through the target once below `feasible`).
fn threshold(p: &dyn Fn(f64) -> f64, target: f64, lo: f64, feasible: f64) -> f64 {
    let (mut a, mut b) = (lo.ln(), feasible.ln());
    assert!(p(lo) < target && p(feasible) >= target);
    for _ in 0..100 {
        let m = 0.5 * (a + b);
        if p(m.exp()) >= target { b = m } else { a = m }
    }
    b.exp()
}

fn chosen(k: &KindTune) -> f64 {
    match &k.outcome {
        Outcome::Chosen { choice } => choice.weight,
        Outcome::NotReached { .. } => f64::NAN,
    }
}

/// Runs the tuner on `seeds` seeds and returns `ln(chosen / optimum)` per seed (NaN: target not
/// reached) and the shapes of the final success models.
fn sweep(
    p: impl Fn(f64) -> f64 + Copy,
    base: impl Fn(f64) -> f64 + Copy,
    settings: &TuneSettings,
    optimum: f64,
    seeds: u64,
) -> (Vec<f64>, Vec<String>) {
    let mut errs = Vec::new();
    let mut shapes = Vec::new();
    for seed in 0..seeds {
        let mut e = Synthetic::new(p, base, 4.0, seed);
        let k = tune("resolution_time", settings, &mut e).unwrap();
        assert!(k.runs_used <= settings.budget && e.evaluations == k.runs_used);
        errs.push((chosen(&k) / optimum).ln());
        shapes.push(k.success_model.shape.clone());
    }
    (errs, shapes)
}

fn summary(errs: &[f64]) -> String {
    let mut v: Vec<f64> = errs.iter().map(|e| e.abs()).collect();
    v.sort_by(f64::total_cmp);
    format!(
        "median |ln ratio| {:.3}, 90th percentile {:.3}, not reached {}",
        v[v.len() / 2],
        v[(9 * v.len()) / 10 - 1],
        errs.iter().filter(|e| e.is_nan()).count()
    )
}

/// The stated tolerance: the chosen w within a factor 1.5 of the true optimum
/// (`|ln(w / w*)| <= ln 1.5`), about one step of the paper's grid (100, 150, 200, 300).
const TOLERANCE: f64 = 0.405_465_108_108_164_4;

/// The fraction of `errs` within [`TOLERANCE`] (a NaN, target not reached, is outside).
fn within(errs: &[f64], tol: f64) -> f64 {
    errs.iter().filter(|e| e.abs() <= tol).count() as f64 / errs.len() as f64
}

/// The base reward of every known-answer test: decreasing in w (a run pays for information with
/// base reward), so the optimum is the smallest w whose success reaches the target.
fn base(w: f64) -> f64 {
    50.0 - 4.0 * w.ln()
}

/// Success logistic in ln w, `sigmoid(2.5 (ln w - ln 10))`, target 0.85: the optimum is
/// `w* = 10 exp(logit(0.85) / 2.5) = 20.01`. Over 100 seeds, with the default settings (budget
/// 120 runs) on [1, 1000], the tuner's w is within a factor 1.5 of w* in at least 90 % of seeds,
/// every tune stays within its budget, and every tune reaches the target.
#[test]
fn logistic_success_known_optimum_within_tolerance() {
    let s = TuneSettings::new(0.85, 1.0, 1000.0);
    let p = |w: f64| sigmoid(2.5 * (w.ln() - 10f64.ln()));
    let opt = threshold(&p, 0.85, 1.0, 1000.0);
    assert!((opt - 10.0 * (logit(0.85) / 2.5).exp()).abs() < 1e-9);
    let (errs, _) = sweep(p, base, &s, opt, 100);
    let rate = within(&errs, TOLERANCE);
    eprintln!(
        "logistic: w* = {opt:.2}; within a factor 1.5 in {:.0} % of seeds, within 1.25 in {:.0} %; {}",
        100.0 * rate,
        100.0 * within(&errs, 1.25f64.ln()),
        summary(&errs)
    );
    assert!(rate >= 0.9, "{rate}");
    assert!(errs.iter().all(|e| e.is_finite()));
}

fn logit(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}

/// A success curve that rises and falls (0.97 sigmoid(3 ln(w/8)) (1 - sigmoid(3 ln(w/300))):
/// feasible for target 0.85 only between about 15 and 160, 0.03 at w = 1000). What is checked,
/// over 100 seeds with the default settings: (a) the final success model is reported
/// non-monotone (degree >= 2, the fitted curve falls somewhere over the range) in at least 90 %
/// of seeds; (b) the chosen w is within a factor 1.5 of the true optimum, the lower edge of the
/// feasible band (`w* = 15.4`), in at least 90 %. And, so that the check is known to matter: the
/// same tuner restricted to a monotone model (`max_degree = 1`) is within the tolerance in at
/// most 10 % of seeds (a monotone logistic through a rise and a fall does not reach 0.85).
#[test]
fn non_monotone_success_is_not_mistaken_for_monotone() {
    let s = TuneSettings::new(0.85, 1.0, 1000.0);
    let p = |w: f64| 0.97 * sigmoid(3.0 * (w / 8.0).ln()) * (1.0 - sigmoid(3.0 * (w / 300.0).ln()));
    let opt = threshold(&p, 0.85, 1.0, 50.0);
    assert!(p(1000.0) < 0.05 && p(100.0) > 0.85 && p(200.0) < 0.85);
    let (errs, shapes) = sweep(p, base, &s, opt, 100);
    let non_monotone =
        shapes.iter().filter(|s| *s == "non-monotone").count() as f64 / shapes.len() as f64;
    let rate = within(&errs, TOLERANCE);
    let mut monotone_only = s.clone();
    monotone_only.max_degree = 1;
    let (errs1, shapes1) = sweep(p, base, &monotone_only, opt, 100);
    let rate1 = within(&errs1, TOLERANCE);
    eprintln!(
        "bump: w* = {opt:.2}; reported non-monotone in {:.0} % of seeds; within a factor 1.5 in \
         {:.0} % ({}); monotone-only model: within in {:.0} % ({})",
        100.0 * non_monotone,
        100.0 * rate,
        summary(&errs),
        100.0 * rate1,
        summary(&errs1)
    );
    assert!(non_monotone >= 0.9, "{non_monotone}");
    assert!(rate >= 0.9, "{rate}");
    assert!(shapes1.iter().all(|s| s != "non-monotone"));
    assert!(rate1 <= 0.1, "{rate1}");
}

/// A success curve with a floor and a plateau, as the stored SDA sweep has (about 0.3 without
/// the hypothesis reward, about 0.9 from w = 25 up): `0.3 + 0.65 sigmoid(2 ln(w / 12))`, 0.85 at
/// `w* = 28.1`, at most 0.95. The logistic model is then only an approximation, and the
/// target is 0.1 below the plateau, so the boundary is shallow. What is checked over 100 seeds:
/// the true success at the chosen w is at least `target - 0.05` in at least 90 % of seeds (the
/// choice errs on the safe side), and the chosen w is within a factor 2.5 of w* in at least
/// 90 % (a looser tolerance than for the exact logistic: the curve is flat above w*).
#[test]
fn plateau_success_is_met_within_tolerance() {
    let s = TuneSettings::new(0.85, 1.0, 1000.0);
    let p = |w: f64| 0.3 + 0.65 * sigmoid(2.0 * (w / 12.0).ln());
    let opt = threshold(&p, 0.85, 1.0, 1000.0);
    let (errs, _) = sweep(p, base, &s, opt, 100);
    let met = errs.iter().filter(|e| p(opt * e.exp()) >= 0.80).count() as f64 / 100.0;
    let rate = within(&errs, 2.5f64.ln());
    eprintln!(
        "plateau: w* = {opt:.2}; true success >= 0.80 at the chosen w in {:.0} % of seeds; \
         within a factor 2.5 in {:.0} %, 2 in {:.0} %, 1.5 in {:.0} %; {}",
        100.0 * met,
        100.0 * rate,
        100.0 * within(&errs, 2f64.ln()),
        100.0 * within(&errs, TOLERANCE),
        summary(&errs)
    );
    assert!(met >= 0.9, "{met}");
    assert!(rate >= 0.9, "{rate}");
}

/// The validation, on the logistic curve of
/// [`logistic_success_known_optimum_within_tolerance`], over 100 seeds: the chosen w, validated on
/// 50 fresh runs (run indices 1000 to 1049, seeds the tune never used), meets the target within
/// one binomial SE in at least 90 % of seeds; and the paper's way (20 runs at each of six weights,
/// here the paper's own grid 25, 50, 100, 150, 200, 300, every weight validated the same way, the
/// best validated base reward among those that meet the target) does not beat the tune's validated
/// base reward by more than one combined SEM in at least 85 % of seeds (a regression bound:
/// measured 86 %; in the others the tune chose a weight above the grid's 25, where w* = 20).
#[test]
fn validated_on_fresh_runs_and_against_the_paper_s_grid() {
    use mdh_tune::validate;
    let s = TuneSettings::new(0.85, 1.0, 1000.0);
    let p = |w: f64| sigmoid(2.5 * (w / 10.0).ln());
    let grid = [25.0, 50.0, 100.0, 150.0, 200.0, 300.0];
    let (mut meets, mut not_beaten, mut true_not_beaten) = (0, 0, 0);
    for seed in 0..100 {
        let mut e = Synthetic::new(p, base, 4.0, seed);
        let c = tune("resolution_time", &s, &mut e)
            .unwrap()
            .chosen()
            .unwrap()
            .clone();
        let v = validate(&mut e, c.point, c.weight, 1000, 50).unwrap();
        meets += v.meets(0.85) as usize;
        // The grid's weights get points of their own (their seeds differ from the tune's).
        let best = grid
            .iter()
            .enumerate()
            .map(|(i, w)| validate(&mut e, 100 + i, *w, 0, 20).unwrap())
            .filter(|g| g.success_rate() >= 0.85)
            .max_by(|a, b| a.base_reward_mean.total_cmp(&b.base_reward_mean))
            .map(|g| validate(&mut e, g.point, g.weight, 1000, 50).unwrap())
            .filter(|g| g.meets(0.85));
        let Some(g) = best else {
            not_beaten += 1;
            true_not_beaten += 1;
            continue;
        };
        let se = (v.base_reward_sem.powi(2) + g.base_reward_sem.powi(2)).sqrt();
        not_beaten += (v.base_reward_mean >= g.base_reward_mean - se) as usize;
        true_not_beaten += (base(c.weight) >= base(g.weight)) as usize;
    }
    eprintln!(
        "validation: meets the target within one SE in {meets} % of seeds; the paper's grid does \
         not beat it by more than one SEM in {not_beaten} %, by its true base reward in \
         {true_not_beaten} %"
    );
    assert!(meets >= 90, "{meets}");
    assert!(not_beaten >= 85, "{not_beaten}");
}

/// The failure seen on SDA with the entropy reward: success in time flat and noisy just above
/// the target over most of the range (0.755 at w = 1, 0.85 at `w* = 3.08`, 0.88 from about
/// w = 10 to 300: `0.88 - 0.14 (1 - sigmoid(3 ln(w / 2)))`) while the base reward falls steeply
/// with w (`-2.2 ln w`, noise sd 1.5), on the SDA range [1, 300]. A logistic fit of such runs
/// puts its 0.85 crossing anywhere in the range, and a tuner that chose its crossing chose
/// weights far up the range with no runs of their own. What is checked over 100 seeds with the
/// default settings: (a) every chosen w has at least `support_runs` runs at it or at a grid
/// neighbour; (b) a weight is chosen in at least 90 % of seeds; (c) the chosen w's true base
/// reward is at least that of the paper's way (20 runs at each of 25, 50, 100, 150, 200, 300,
/// the cheapest whose observed success reaches the target) in at least 75 % of seeds (measured
/// 83 %; 78 % with the plain logistic alone); (d) its true success is at least 0.80 in at least
/// 80 % (measured 80 %, 82 % with the plain logistic alone: the price of cheap weights, as 0.85
/// is hard to tell from 0.80 by a few dozen runs). A tuner that chose the
/// fit's crossing without runs there fails (a) in 22 seeds, (b) with 89 % and (c) with 72 %.
#[test]
fn a_flat_noisy_success_takes_the_cheapest_supported_weight() {
    let s = TuneSettings::new(0.85, 1.0, 300.0);
    let p = |w: f64| 0.88 - 0.14 * (1.0 - sigmoid(3.0 * (w / 2.0).ln()));
    let base = |w: f64| -2.2 * w.ln();
    let opt = threshold(&p, 0.85, 1.0, 300.0);
    assert!((opt - 3.085).abs() < 0.01 && p(10.0) > 0.875 && p(300.0) < 0.8801);
    let paper = [25.0, 50.0, 100.0, 150.0, 200.0, 300.0];
    let (mut errs, mut unsupported, mut chosen_n, mut not_worse, mut met) =
        (Vec::new(), 0, 0, 0, 0);
    for seed in 0..100 {
        let mut e = Synthetic::new(p, base, 1.5, seed);
        let k = tune("entropy", &s, &mut e).unwrap();
        assert!(k.runs_used <= s.budget);
        let w = chosen(&k);
        errs.push((w / opt).ln());
        // The grid's weights get points of their own (their seeds differ from the tune's).
        let g = paper
            .iter()
            .enumerate()
            .map(|(i, w)| mdh_tune::validate(&mut e, 100 + i, *w, 0, 20).unwrap())
            .find(|g| g.success_rate() >= 0.85)
            .map_or(f64::NEG_INFINITY, |g| base(g.weight));
        if let Outcome::Chosen { choice } = &k.outcome {
            chosen_n += 1;
            let near: usize = k
                .tried
                .iter()
                .filter(|t| t.summary.point.abs_diff(choice.point) <= 1)
                .map(|t| t.summary.runs)
                .sum();
            unsupported += (near < s.support_runs) as usize;
            not_worse += (base(w) >= g) as usize;
            met += (p(w) >= 0.80) as usize;
        }
    }
    eprintln!(
        "flat: w* = {opt:.2}; chosen in {chosen_n} % of seeds, {unsupported} without support; true \
         base reward not below the paper's grid's in {not_worse} %; true success >= 0.80 in \
         {met} %; within a factor 2.5 of w* in {:.0} %; {}",
        100.0 * within(&errs, 2.5f64.ln()),
        summary(&errs)
    );
    assert_eq!(unsupported, 0);
    assert!(chosen_n >= 90, "{chosen_n}");
    assert!(not_worse >= 75, "{not_worse}");
    assert!(met >= 80, "{met}");
}

/// A success curve with a floor and a plateau, as the entropy reward's: a floor of 0.6 at small w
/// (the success without the hypothesis reward's help), rising over a factor of about 3 in w to a
/// plateau of 0.92 below 1 that lasts to the end of the range: `0.6 + 0.32 sigmoid(6 ln(w / 6))`,
/// 0.85 at `w* = 7.42`, with the base reward falling in w (`-2.2 ln w`, noise sd 4) on the SDA
/// range [1, 300]. A plain logistic in a polynomial of `ln w` goes to 0 and 1 at the ends of the
/// range, so it bends the step into a slope and puts the weights just above the step below the
/// target. What is checked over 100 seeds with the default settings: the chosen w is within a
/// factor 2 of w* in at least 90 % of seeds (measured 90 %; 85 % with the plain logistic alone),
/// and within a factor 1.5 in at least 80 % (measured 85 %; 77 % with the plain logistic alone).
#[test]
fn floor_and_plateau_success_known_optimum_within_tolerance() {
    let s = TuneSettings::new(0.85, 1.0, 300.0);
    let p = |w: f64| 0.6 + 0.32 * sigmoid(6.0 * (w / 6.0).ln());
    let base = |w: f64| -2.2 * w.ln();
    let opt = threshold(&p, 0.85, 1.0, 300.0);
    assert!((opt - 7.42).abs() < 0.01 && p(1.0) < 0.601 && p(300.0) > 0.919);
    let (errs, _) = sweep(p, base, &s, opt, 100);
    let (rate, rate15) = (within(&errs, 2f64.ln()), within(&errs, TOLERANCE));
    eprintln!(
        "floor and plateau: w* = {opt:.2}; within a factor 2 in {:.0} % of seeds, 1.5 in {:.0} %; \
         true success >= 0.80 at the chosen w in {} %; {}",
        100.0 * rate,
        100.0 * rate15,
        errs.iter().filter(|e| p(opt * e.exp()) >= 0.80).count(),
        summary(&errs)
    );
    assert!(rate >= 0.9, "{rate}");
    assert!(rate15 >= 0.8, "{rate15}");
}
