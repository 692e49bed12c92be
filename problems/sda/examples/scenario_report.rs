//! Prints the SDA scenario (sites, visibility windows, nominal plan) and writes the predicted
//! range difference between hypotheses at the sites (CSV + SVG) for the separability analysis.
//!
//! `cargo run -p sda --example scenario_report -- [out_dir]` (default `docs/experiments/figures`).

fn main() {
    if let Err(e) = sda_report::run() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

#[allow(clippy::needless_range_loop)]
mod sda_report {
    use nalgebra::{DMatrix, DVector};
    use sda::physics::propagate;
    use sda::{OOI, OrbitState, Sda, SdaParams};
    use std::fmt::Write as _;

    const DEG: f64 = std::f64::consts::PI / 180.0;

    pub fn run() -> Result<(), Box<dyn std::error::Error>> {
        let out_dir = std::env::args()
            .nth(1)
            .unwrap_or_else(|| "docs/experiments/figures".into());
        let mut params = SdaParams::default();
        // optional overrides for the sensitivity analysis in docs/experiments/sda.md
        // `SDA_NOMINAL_PLAN=greedy_max_min`: the informative-nominal variant's plan rule
        if let Ok(v) = std::env::var("SDA_NOMINAL_PLAN") {
            params.nominal_plan = match v.as_str() {
                "greedy_max_min" => sda::NominalPlanRule::GreedyMaxMin,
                "table1" => sda::NominalPlanRule::table1(params.objects.len()),
                other => {
                    return Err(
                        format!("SDA_NOMINAL_PLAN={other}: greedy_max_min or table1").into(),
                    );
                }
            };
        }
        if let Ok(v) = std::env::var("SDA_B") {
            params.hypothesis_ballistic_coefficients = v
                .split(',')
                .map(|x| x.trim().parse())
                .collect::<Result<_, _>>()?;
        }
        if let Ok(v) = std::env::var("SDA_RANGE_SIGMA") {
            params.range_sigma_m = v.parse()?;
        }
        if let Ok(v) = std::env::var("SDA_ANGLE_SIGMA") {
            params.angle_sigma_deg = v.parse()?;
        }
        let hyps = Sda::hypotheses(&params)?;
        let sda = &hyps[0];
        let horizon = params.horizon_steps;
        let dt = params.step_s;
        println!("## Sites");
        for (j, s) in sda.sites().iter().enumerate() {
            println!(
                "sensor {j}: lat {:.3} deg, lon {:.3} deg",
                s.latitude / DEG,
                s.longitude / DEG
            );
        }
        println!("\n## Visibility windows (time index k, time k*{dt} s)");
        for (o, obj) in params.objects.iter().enumerate() {
            for j in 0..sda.sensor_count() {
                let w = sda.visibility_windows(o, j);
                if !w.is_empty() {
                    let s: Vec<String> = w
                        .iter()
                        .map(|(a, b)| {
                            format!("{a}-{b} ({:.0}-{:.0} s)", *a as f64 * dt, *b as f64 * dt)
                        })
                        .collect();
                    println!("{} / sensor {j}: {}", obj.name, s.join(", "));
                }
            }
        }
        println!("\n## Nominal plan (step t: target per sensor, measured at (t+1)*{dt} s)");
        let mut counts = vec![0usize; params.objects.len()];
        let mut ooi_obs_in_time = 0;
        for (t, step) in sda.nominal_plan().iter().enumerate() {
            for o in step.iter().flatten() {
                counts[*o] += 1;
                if *o == OOI && (t + 1) as f64 * dt <= params.decision_deadline_s {
                    ooi_obs_in_time += 1;
                }
            }
            if step.iter().any(|s| s.is_some()) {
                println!("t={t:2}: {step:?}");
            }
        }
        println!("planned observations per object: {counts:?}");
        println!("OOI observations in the nominal plan before tau: {ooi_obs_in_time}");

        // predicted measurements of each hypothesis from the initial mean
        let n_h = hyps.len();
        let mut traj: Vec<Vec<OrbitState>> = Vec::new();
        for h in &hyps {
            let mut x = h.initial_mean();
            let mut v = vec![x];
            for _ in 0..horizon {
                x = h.propagate_step(&x);
                v.push(x);
            }
            traj.push(v);
        }
        let mut csv = String::from("time_s,sensor,visible,range_h0_m");
        for i in 1..n_h {
            write!(csv, ",range_h{i}_minus_h0_m")?;
        }
        csv.push('\n');
        let mut series: Vec<Vec<(f64, f64)>> = vec![Vec::new(); n_h - 1];
        for k in 1..=horizon {
            for j in 0..sda.sensor_count() {
                let m0 = sda.topocentric(&traj[0][k], k, j);
                let vis = m0.elevation >= params.elevation_mask_deg * DEG;
                write!(csv, "{},{j},{},{:.3}", k as f64 * dt, vis as u8, m0.range)?;
                for i in 1..n_h {
                    let mi = sda.topocentric(&traj[i][k], k, j);
                    write!(csv, ",{:.3}", mi.range - m0.range)?;
                    if vis {
                        series[i - 1].push((k as f64 * dt, mi.range - m0.range));
                    }
                }
                csv.push('\n');
            }
        }
        std::fs::create_dir_all(&out_dir)?;
        std::fs::write(format!("{out_dir}/sda-range-difference.csv"), &csv)?;
        std::fs::write(
            format!("{out_dir}/sda-range-difference.svg"),
            svg_plot(&series, &params, horizon as f64 * dt),
        )?;
        std::fs::write(format!("{out_dir}/sda-visibility.svg"), gantt(sda, &params))?;
        println!(
            "\nwrote {out_dir}/sda-range-difference.{{csv,svg}} and {out_dir}/sda-visibility.svg"
        );

        // linear-Gaussian separability: stacked measurements z = h(x0) under each hypothesis,
        // covariance J P0 J^T + R; d2 = dmu^T S^-1 dmu (the expected log-likelihood ratio is d2/2)
        let focused: Vec<(usize, usize)> = (1..=horizon)
            .filter(|&k| k as f64 * dt <= params.decision_deadline_s)
            .flat_map(|k| (0..sda.sensor_count()).map(move |j| (k, j)))
            .filter(|&(k, j)| sda.nominally_visible(k, j, OOI))
            .collect();
        let nominal: Vec<(usize, usize)> = focused
            .iter()
            .copied()
            .filter(|&(k, j)| sda.nominal_plan()[k - 1][j] == Some(OOI))
            .collect();
        println!(
            "\n## Separability before tau (d2 = Mahalanobis^2 of the mean difference; E[LLR] = d2/2)"
        );
        println!(
            "focused tasking: {} OOI measurements; nominal plan: {}",
            focused.len(),
            nominal.len()
        );
        for (name, set) in [("focused", &focused), ("nominal", &nominal)] {
            for a in 0..n_h {
                for b in (a + 1)..n_h {
                    let d2 = separation(&hyps, a, b, set);
                    println!("{name}: H{a} vs H{b}: d2 = {d2:.2}");
                }
            }
        }
        Ok(())
    }

    fn stacked(h: &Sda, x0: &OrbitState, set: &[(usize, usize)]) -> DVector<f64> {
        let mut z = DVector::zeros(3 * set.len());
        let mut x = *x0;
        let mut k_now = 0;
        for (i, &(k, j)) in set.iter().enumerate() {
            while k_now < k {
                x = propagate(
                    &x,
                    h.params().step_s,
                    h.params().max_substep_s,
                    h.ooi_ballistic_coefficient(),
                    h.forces(),
                );
                k_now += 1;
            }
            let m = h.topocentric(&x, k, j);
            z[3 * i] = m.range;
            z[3 * i + 1] = m.azimuth;
            z[3 * i + 2] = m.elevation;
        }
        z
    }

    fn separation(hyps: &[Sda], a: usize, b: usize, set: &[(usize, usize)]) -> f64 {
        if set.is_empty() {
            return 0.0;
        }
        let p = hyps[0].params();
        let x0 = hyps[0].initial_mean();
        let za = stacked(&hyps[a], &x0, set);
        let zb = stacked(&hyps[b], &x0, set);
        let mut dmu = &zb - &za;
        for i in 0..set.len() {
            dmu[3 * i + 1] = sda::physics::wrap_pi(dmu[3 * i + 1]);
        }
        // Jacobian of hypothesis a's stacked measurement w.r.t. x0 by central differences
        let n = za.len();
        let mut jac = DMatrix::zeros(n, 6);
        for c in 0..6 {
            let eps = if c < 3 { 1.0 } else { 1e-3 };
            let mut xp = x0;
            let mut xm = x0;
            xp[c] += eps;
            xm[c] -= eps;
            let mut d = stacked(&hyps[a], &xp, set) - stacked(&hyps[a], &xm, set);
            for i in 0..set.len() {
                d[3 * i + 1] = sda::physics::wrap_pi(d[3 * i + 1]);
            }
            jac.set_column(c, &(d / (2.0 * eps)));
        }
        let ps = p.initial_position_sigma_m.powi(2);
        let vs = p.initial_velocity_sigma_mps.powi(2);
        let p0 = DMatrix::from_diagonal(&DVector::from_vec(vec![ps, ps, ps, vs, vs, vs]));
        let mut s = &jac * p0 * jac.transpose();
        let sa = (p.angle_sigma_deg * DEG).powi(2);
        for i in 0..set.len() {
            s[(3 * i, 3 * i)] += p.range_sigma_m.powi(2);
            s[(3 * i + 1, 3 * i + 1)] += sa;
            s[(3 * i + 2, 3 * i + 2)] += sa;
        }
        match s.cholesky() {
            Some(c) => dmu.dot(&c.solve(&dmu)),
            None => f64::NAN,
        }
    }

    /// Visibility windows (bars) of every object from every site, with the nominal plan's
    /// observations marked (black ticks) and the deadline tau.
    fn gantt(sda: &Sda, params: &SdaParams) -> String {
        let n_obj = params.objects.len();
        let n_s = sda.sensor_count();
        let (w, row, m, left) = (760.0, 16.0, 30.0, 110.0);
        let h = m * 2.0 + row * (n_obj * n_s) as f64 + 20.0;
        let dt = params.step_s;
        let t_max = params.horizon_steps as f64 * dt;
        let x = |t: f64| left + (w - left - m) * t / t_max;
        let colors = ["#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e"];
        let mut s = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"11\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
        );
        for j in 0..n_s {
            for o in 0..n_obj {
                let r = j * n_obj + o;
                let y = m + row * r as f64;
                let _ = writeln!(
                    s,
                    "<text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">sensor {j} / {}</text>",
                    left - 6.0,
                    y + row * 0.7,
                    params.objects[o].name
                );
                for (a, b) in sda.visibility_windows(o, j) {
                    let (x0, x1) = (x((a as f64 - 0.5) * dt), x((b as f64 + 0.5) * dt));
                    let _ = writeln!(
                        s,
                        "<rect x=\"{x0:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{}\" opacity=\"0.6\"/>",
                        y + 2.0,
                        x1 - x0,
                        row - 4.0,
                        colors[o % colors.len()]
                    );
                }
                for (t, step) in sda.nominal_plan().iter().enumerate() {
                    if step[j] == Some(o) {
                        let xt = x((t + 1) as f64 * dt);
                        let _ = writeln!(
                            s,
                            "<line x1=\"{xt:.1}\" y1=\"{:.1}\" x2=\"{xt:.1}\" y2=\"{:.1}\" stroke=\"black\" stroke-width=\"2\"/>",
                            y + 1.0,
                            y + row - 1.0
                        );
                    }
                }
            }
        }
        let bottom = m + row * (n_obj * n_s) as f64;
        let tau = x(params.decision_deadline_s);
        let _ = writeln!(
            s,
            "<line x1=\"{tau:.1}\" y1=\"{}\" x2=\"{tau:.1}\" y2=\"{bottom}\" stroke=\"gray\" stroke-dasharray=\"4\"/><text x=\"{:.1}\" y=\"{}\">tau = {} s</text>",
            m - 10.0,
            tau + 3.0,
            m - 12.0,
            params.decision_deadline_s
        );
        for k in 0..=6 {
            let t = t_max * k as f64 / 6.0;
            let _ = writeln!(
                s,
                "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"middle\">{t:.0}</text>",
                x(t),
                bottom + 14.0
            );
        }
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">time since epoch (s): bars = elevation >= {} deg (nominal orbits), ticks = nominal plan</text>",
            w / 2.0,
            h - 6.0,
            params.elevation_mask_deg
        );
        s.push_str("</svg>\n");
        s
    }

    /// One panel per hypothesis pair (own y scale), the +-1 sigma range noise as a grey band.
    fn svg_plot(series: &[Vec<(f64, f64)>], params: &SdaParams, t_max: f64) -> String {
        let (w, ph, m) = (720.0, 220.0, 60.0);
        let h = ph * series.len() as f64 + 40.0;
        let colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd"];
        let mut s = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
        );
        let x = |t: f64| m + (w - 2.0 * m) * t / t_max;
        for (i, pts) in series.iter().enumerate() {
            let top = 10.0 + ph * i as f64;
            let bottom = top + ph - 40.0;
            let ymax = pts
                .iter()
                .map(|p| p.1.abs())
                .fold(params.range_sigma_m, f64::max)
                * 1.1;
            let y = |v: f64| (top + bottom) / 2.0 - (bottom - top) / 2.0 * v / ymax;
            let sig = params.range_sigma_m;
            let _ = writeln!(
                s,
                "<rect x=\"{m}\" y=\"{:.1}\" width=\"{}\" height=\"{:.1}\" fill=\"#ddd\"/>",
                y(sig),
                w - 2.0 * m,
                y(-sig) - y(sig)
            );
            let _ = writeln!(
                s,
                "<line x1=\"{m}\" y1=\"{:.1}\" x2=\"{}\" y2=\"{:.1}\" stroke=\"black\"/>",
                y(0.0),
                w - m,
                y(0.0)
            );
            let _ = writeln!(
                s,
                "<line x1=\"{m}\" y1=\"{top}\" x2=\"{m}\" y2=\"{bottom}\" stroke=\"black\"/>"
            );
            let tau = x(params.decision_deadline_s);
            let _ = writeln!(
                s,
                "<line x1=\"{tau:.1}\" y1=\"{top}\" x2=\"{tau:.1}\" y2=\"{bottom}\" stroke=\"gray\" stroke-dasharray=\"4\"/><text x=\"{:.1}\" y=\"{}\">tau</text>",
                tau + 3.0,
                top + 12.0
            );
            for k in 0..=6 {
                let t = t_max * k as f64 / 6.0;
                let _ = writeln!(
                    s,
                    "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"middle\">{t:.0}</text>",
                    x(t),
                    bottom + 14.0
                );
            }
            for v in [-ymax / 1.1, 0.0, ymax / 1.1] {
                let _ = writeln!(
                    s,
                    "<text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{v:.0}</text>",
                    m - 4.0,
                    y(v) + 4.0
                );
            }
            let c = colors[i % colors.len()];
            for &(t, v) in pts {
                let _ = writeln!(
                    s,
                    "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3\" fill=\"{c}\"/>",
                    x(t),
                    y(v)
                );
            }
            let _ = writeln!(
                s,
                "<text x=\"{}\" y=\"{}\" fill=\"{c}\">range(H{}, B = {}) - range(H0, B = {}) [m]; grey: +-1 sigma range noise</text>",
                m + 10.0,
                top + 12.0,
                i + 1,
                params.hypothesis_ballistic_coefficients[i + 1],
                params.hypothesis_ballistic_coefficients[0]
            );
        }
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">time since epoch (s); points: steps at which a site sees the OOI (nominal mean trajectory)</text>",
            w / 2.0,
            h - 8.0
        );
        s.push_str("</svg>\n");
        s
    }
}
