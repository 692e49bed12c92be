//! Every config field's bad value is rejected before any run, with an error naming the field and
//! the value (table-driven), and every shipped config is valid.

use mdh_tests::{spec_of, toy_config, toy_dpw_config, vdptrack_tiny_config};
use serde_json::{Value, json};

/// How to break a valid config.
enum Edit {
    Set(&'static str, Value),
    Remove(&'static str),
}

fn apply(mut c: Value, edit: &Edit) -> Value {
    match edit {
        Edit::Set(ptr, v) => {
            let (parent, key) = ptr.rsplit_once('/').unwrap();
            let target = if parent.is_empty() {
                &mut c
            } else {
                c.pointer_mut(parent).unwrap()
            };
            match target {
                Value::Object(m) => {
                    m.insert(key.to_string(), v.clone());
                }
                Value::Array(a) => a[key.parse::<usize>().unwrap()] = v.clone(),
                _ => panic!("bad pointer {ptr}"),
            }
        }
        Edit::Remove(ptr) => {
            let (parent, key) = ptr.rsplit_once('/').unwrap();
            let target = if parent.is_empty() {
                &mut c
            } else {
                c.pointer_mut(parent).unwrap()
            };
            target.as_object_mut().unwrap().remove(key);
        }
    }
    c
}

/// (what, base config, edit, the field the error must name).
type Case = (&'static str, Box<dyn Fn() -> Value>, Edit, &'static str);

#[test]
fn every_bad_value_is_rejected_naming_its_field() {
    use Edit::*;
    let toy = || toy_config("out", 2);
    let dpw = || toy_dpw_config("out", 2);
    let vdp = || vdptrack_tiny_config("out");
    let pomcpow = || {
        let mut c = toy_config("out", 2);
        c["planner"] = json!({"type": "pomcpow", "tree_queries": 20, "bag_size": 8});
        c
    };
    let fixed = || {
        let mut c = toy_config("out", 2);
        c["planner"] = json!({"type": "fixed", "action": 1});
        c
    };
    // The shipped SDA config (every scenario number in the file).
    let sda = || {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/sda.json");
        serde_json::from_str::<Value>(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let cases: Vec<Case> = vec![
        ("empty name", Box::new(toy), Set("/name", json!("")), "name"),
        (
            "name with a space",
            Box::new(toy),
            Set("/name", json!("a b")),
            "name",
        ),
        (
            "unknown problem",
            Box::new(toy),
            Set("/problem/type", json!("tiger")),
            "problem.type",
        ),
        (
            "toy horizon",
            Box::new(toy),
            Set("/problem/horizon", json!(0)),
            "problem.horizon",
        ),
        (
            "toy discount",
            Box::new(toy),
            Set("/problem/discount", json!(1.5)),
            "problem.discount",
        ),
        (
            "toy rewards",
            Box::new(toy),
            Set("/problem/rewards", json!([])),
            "problem.rewards",
        ),
        (
            "toy p_one value",
            Box::new(toy),
            Set("/problem/p_one/1/0", json!(1.0)),
            "problem.p_one[1][0]",
        ),
        (
            "toy p_one row",
            Box::new(toy),
            Set("/problem/p_one/1", json!([0.5])),
            "problem.p_one[1]",
        ),
        (
            "toy unknown field",
            Box::new(toy),
            Set("/problem/horizn", json!(3)),
            "problem",
        ),
        (
            "prior length",
            Box::new(toy),
            Set("/prior", json!([0.5, 0.5])),
            "prior",
        ),
        (
            "prior negative",
            Box::new(toy),
            Set("/prior", json!([0.5, 0.6, -0.1])),
            "prior[2]",
        ),
        (
            "prior sum",
            Box::new(toy),
            Set("/prior", json!([0.3, 0.3, 0.3])),
            "prior",
        ),
        (
            "true hypothesis index",
            Box::new(toy),
            Set("/true_hypothesis", json!(3)),
            "true_hypothesis",
        ),
        (
            "true hypothesis rule",
            Box::new(toy),
            Set("/true_hypothesis", json!("random")),
            "true_hypothesis",
        ),
        (
            "belief for toy",
            Box::new(toy),
            Set(
                "/belief",
                json!({"type": "particle_filter", "particles": 5}),
            ),
            "belief.type",
        ),
        (
            "belief type",
            Box::new(toy),
            Set("/belief", json!({"type": "kalman"})),
            "belief",
        ),
        (
            "eps zero",
            Box::new(toy),
            Set("/decision/eps", json!(0.0)),
            "decision.eps",
        ),
        (
            "eps above one",
            Box::new(toy),
            Set("/decision/eps", json!(1.2)),
            "decision.eps",
        ),
        (
            "tau zero",
            Box::new(toy),
            Set("/decision/tau", json!(0)),
            "decision.tau",
        ),
        (
            "decision unknown field",
            Box::new(toy),
            Set("/decision/delta", json!(1)),
            "decision",
        ),
        (
            "empty sweep",
            Box::new(toy),
            Set("/sweep", json!([])),
            "sweep",
        ),
        (
            "reward kind",
            Box::new(toy),
            Set("/sweep/0/reward", json!("entropyy")),
            "sweep[0].reward",
        ),
        (
            "no weights",
            Box::new(toy),
            Set("/sweep/1/weights", json!([])),
            "sweep[1].weights",
        ),
        (
            "negative weight",
            Box::new(toy),
            Set("/sweep/1/weights/0", json!(-1.0)),
            "sweep[1].weights[0]",
        ),
        (
            "weights for none",
            Box::new(toy),
            Set("/sweep/0/weights", json!([3.0])),
            "sweep[0].weights",
        ),
        (
            "duplicate point",
            Box::new(toy),
            Set("/sweep/1/weights", json!([2.0, 2.0])),
            "sweep[1].weights[1]",
        ),
        (
            "planner type",
            Box::new(toy),
            Set("/planner/type", json!("mcts")),
            "planner",
        ),
        (
            "fixed action",
            Box::new(fixed),
            Set("/planner/action", json!(5)),
            "planner.action",
        ),
        (
            "tree_queries",
            Box::new(dpw),
            Set("/planner/tree_queries", json!(0)),
            "planner.tree_queries",
        ),
        (
            "depth",
            Box::new(dpw),
            Set("/planner/depth", json!(0)),
            "planner.depth",
        ),
        (
            "exploration_constant",
            Box::new(dpw),
            Set("/planner/exploration_constant", json!(-1.0)),
            "planner.exploration_constant",
        ),
        (
            "k_action",
            Box::new(dpw),
            Set("/planner/k_action", json!(0.0)),
            "planner.k_action",
        ),
        (
            "alpha_action",
            Box::new(dpw),
            Set("/planner/alpha_action", json!(1.5)),
            "planner.alpha_action",
        ),
        (
            "k_state",
            Box::new(dpw),
            Set("/planner/k_state", json!(-1.0)),
            "planner.k_state",
        ),
        (
            "alpha_state",
            Box::new(dpw),
            Set("/planner/alpha_state", json!(-0.1)),
            "planner.alpha_state",
        ),
        (
            "max_time_s",
            Box::new(dpw),
            Set("/planner/max_time_s", json!(0.0)),
            "planner.max_time_s",
        ),
        (
            "keep_tree",
            Box::new(dpw),
            Set("/planner/keep_tree", json!(true)),
            "planner.keep_tree",
        ),
        (
            "rollout action",
            Box::new(dpw),
            Set("/planner/rollout", json!({"type": "fixed", "action": 7})),
            "planner.rollout.action",
        ),
        (
            "rollout type",
            Box::new(dpw),
            Set("/planner/rollout", json!({"type": "greedy"})),
            "planner",
        ),
        (
            "planner unknown field",
            Box::new(dpw),
            Set("/planner/treequeries", json!(5)),
            "planner",
        ),
        (
            "dpw max_cpu_s",
            Box::new(dpw),
            Set("/planner/max_cpu_s", json!(0.0)),
            "planner.max_cpu_s",
        ),
        (
            "pomcpow max_cpu_s",
            Box::new(pomcpow),
            Set("/planner/max_cpu_s", json!(0.0)),
            "planner.max_cpu_s",
        ),
        (
            "pomcpow bag_size",
            Box::new(pomcpow),
            Set("/planner/bag_size", json!(0)),
            "planner.bag_size",
        ),
        (
            "pomcpow min_ess above bag_size",
            Box::new(pomcpow),
            Set("/planner/min_ess", json!(9.0)),
            "planner.min_ess",
        ),
        (
            "pomcpow k_observation",
            Box::new(pomcpow),
            Set("/planner/k_observation", json!(-1.0)),
            "planner.k_observation",
        ),
        (
            "pomcpow unknown field",
            Box::new(pomcpow),
            Set("/planner/bag", json!(8)),
            "planner",
        ),
        ("runs zero", Box::new(toy), Set("/runs", json!(0)), "runs"),
        (
            "runs negative",
            Box::new(toy),
            Set("/runs", json!(-1)),
            "runs",
        ),
        (
            "seed type",
            Box::new(toy),
            Set("/seed", json!("abc")),
            "seed",
        ),
        (
            "max_steps",
            Box::new(toy),
            Set("/max_steps", json!(0)),
            "max_steps",
        ),
        (
            "output",
            Box::new(toy),
            Set("/output", json!("  ")),
            "output",
        ),
        (
            "record_trace type",
            Box::new(toy),
            Set("/record_trace", json!("yes")),
            "record_trace",
        ),
        (
            "unknown top-level field",
            Box::new(toy),
            Set("/extra", json!(1)),
            "extra",
        ),
        ("missing runs", Box::new(toy), Remove("/runs"), "runs"),
        (
            "missing planner",
            Box::new(toy),
            Remove("/planner"),
            "planner",
        ),
        (
            "vdptrack dt",
            Box::new(vdp),
            Set("/problem/params/dt", json!(-0.1)),
            "problem.params.dt",
        ),
        (
            "vdptrack p_detect",
            Box::new(vdp),
            Set("/problem/params/p_detect", json!([0.9, 1.5, 0.6])),
            "problem.params.p_detect[1]",
        ),
        (
            "vdptrack unknown param",
            Box::new(vdp),
            Set("/problem/params/dtt", json!(0.1)),
            "problem",
        ),
        (
            "vdptrack no hypotheses",
            Box::new(vdp),
            Set("/problem/ooi_mus", json!([])),
            "problem.ooi_mus",
        ),
        (
            "vdptrack bad mu",
            Box::new(vdp),
            Set("/problem/ooi_mus/1", json!(-3.0)),
            "problem.ooi_mus[1]",
        ),
        (
            "particles",
            Box::new(vdp),
            Set("/belief/particles", json!(0)),
            "belief.particles",
        ),
        (
            "resample_threshold",
            Box::new(vdp),
            Set("/belief/resample_threshold", json!(2.0)),
            "belief.resample_threshold",
        ),
        (
            "common_random_numbers not a bool",
            Box::new(vdp),
            Set("/belief/common_random_numbers", json!("yes")),
            // serde's tagged enums report the enclosing field, with "expected a boolean".
            "belief",
        ),
        (
            "tree_particles zero",
            Box::new(vdp),
            Set("/belief/tree_particles", json!(0)),
            "belief.tree_particles",
        ),
        (
            "tree_particles above the real belief's",
            Box::new(vdp),
            Set("/belief/tree_particles", json!(21)),
            "belief.tree_particles",
        ),
        (
            "ukf for vdptrack",
            Box::new(vdp),
            Set(
                "/belief",
                json!({"type": "ukf", "alpha": 1.0, "beta": 2.0, "kappa": 0.0}),
            ),
            "belief.type",
        ),
        (
            "sda tau disagrees",
            Box::new(sda),
            Set("/decision/tau", json!(30)),
            "decision.tau",
        ),
        (
            "sda eps disagrees",
            Box::new(sda),
            Set("/decision/eps", json!(0.1)),
            "decision.eps",
        ),
        (
            "factored particle filter for sda",
            Box::new(sda),
            Set(
                "/belief",
                json!({"type": "particle_filter", "particles": 50, "factored": true}),
            ),
            "belief.factored",
        ),
        (
            "factored not a bool",
            Box::new(vdp),
            Set("/belief/factored", json!(1)),
            "belief",
        ),
        (
            "sda exact belief",
            Box::new(sda),
            Set("/belief", json!({"type": "exact"})),
            "belief.type",
        ),
        (
            "sda ukf alpha",
            Box::new(sda),
            Set("/belief/alpha", json!(0.0)),
            "belief.alpha",
        ),
        (
            "sda ukf beta",
            Box::new(sda),
            Set("/belief/beta", json!(-1.0)),
            "belief.beta",
        ),
        (
            "sda action",
            Box::new(sda),
            Set("/planner/rollout", json!({"type": "fixed", "action": 4})),
            "planner.rollout.action",
        ),
        (
            "sda bad param",
            Box::new(sda),
            Set("/problem/params/step_s", json!(-60.0)),
            "problem.params.step_s",
        ),
        (
            "sda nominal plan revisit interval",
            Box::new(sda),
            Set(
                "/problem/params/nominal_plan/revisit/revisit_interval_s/2",
                json!(0.0),
            ),
            "problem.params.nominal_plan.revisit.revisit_interval_s[2]",
        ),
        (
            "sda nominal plan one entry per object",
            Box::new(sda),
            Set(
                "/problem/params/nominal_plan/revisit/last_observed_s",
                json!([0.0, 0.0]),
            ),
            "problem.params.nominal_plan.revisit.last_observed_s",
        ),
        (
            "sda nominal plan missing",
            Box::new(sda),
            Remove("/problem/params/nominal_plan"),
            "problem",
        ),
        (
            "vdptrack prior length",
            Box::new(vdp),
            Set("/prior", json!([0.5, 0.5])),
            "prior",
        ),
    ];
    for (what, base, edit, field) in &cases {
        let good = base();
        assert!(
            spec_of(&good).is_ok(),
            "{what}: base config must be valid: {:?}",
            spec_of(&good).err()
        );
        let bad = apply(good, edit);
        let err = match spec_of(&bad) {
            Ok(_) => panic!("{what}: accepted a bad config"),
            Err(e) => e,
        };
        assert_eq!(err.field, *field, "{what}: wrong field in {err}");
        let msg = err.to_string();
        assert!(
            msg.contains(field) && !err.reason.is_empty(),
            "{what}: {msg}"
        );
        if let Set(_, v) = edit
            && (v.is_number() || v.is_string())
            && !matches!(field, &"problem" | &"planner" | &"decision" | &"belief")
        {
            // The message shows the offending value (numbers as written or formatted).
            let shown = match v {
                Value::String(s) => s.trim().to_string(),
                Value::Number(n) => n.as_f64().unwrap().to_string(),
                _ => unreachable!(),
            };
            assert!(
                msg.contains(&shown) || err.value.contains(&shown) || shown.is_empty(),
                "{what}: value {shown} not in {msg}"
            );
        }
    }
}

#[test]
fn shipped_configs_are_valid() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        // own-problem.json is the outside-problem example's config (its own registry; tested in
        // crates/mdh-experiment/tests/own_problem.rs).
        if p.extension().is_some_and(|x| x == "json")
            && p.file_name().is_some_and(|n| n != "own-problem.json")
        {
            let c = mdh_experiment::Config::from_file(&p)
                .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            c.validate(&mdh_adapters::builtin())
                .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            n += 1;
        }
    }
    assert!(n >= 5, "expected the shipped configs in {}", dir.display());
}
