//! `cargo xtask validate vdptag`: runs POMCPOW and PFT-DPW on VDPTag2 (cardinal barriers by
//! default) with a fixed planning time per step, the real belief tracked by a large SIR particle
//! filter, and prints the mean discounted return +- SEM beside the published numbers
//! (Sunberg & Kochenderfer 2018, 1 s per step in Julia, 1,000 episodes of at most 100 steps),
//! together with the tree queries per second.
//!
//! Settings follow the authors' script (`icaps_2018/vdpbarrier_table.jl`): depth 10; POMCPOW with
//! MaxUCB(100), k_action 25, alpha_action 1/20, k_observation 6, alpha_observation 1/100, a random
//! rollout on the state; PFT-DPW on the particle belief MDP with 10-particle node beliefs (a root
//! belief larger than 20 particles is first resampled down to 10, as their
//! `ObsAdaptiveParticleFilter`), c 90, k_action 20, alpha_action 1/20, k_state 6, alpha_state 1/55,
//! a random rollout from a sampled state; both propose "next ML heading" as the root's first
//! action and random actions after that.

use mdh_belief::{ParticleBelief, ParticleFilter, ParticleFilterConfig};
use mdh_benchmarks::{TagAction, TagState, VdpTag2, VdpTag2Params};
use mdh_core::{
    DecisionRule, HypothesisReward, HypothesisRewardKind, JointBelief, MdhBmdp, Mdp, Planner,
    Pomdp, RandomPolicy, Result as CoreResult, StateOf, StateRollout, Update, Updater, derive_seed,
    rng_from_seed,
};
use mdh_planner::{
    ActionGenerator, BeliefView, Dpw, DpwConfig, FoRollout, MaxUcb, NodeInfo, ParticleSet, Pomcpow,
    PomcpowActionGenerator, PomcpowConfig,
};
use nalgebra::Vector2;
use rand::Rng;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

const USAGE: &str = "usage: cargo xtask validate vdptag [--episodes N (100)] [--time-per-step SECONDS (0.1)] \
[--max-steps N (100)] [--filter-particles N (100000)] [--planners pomcpow,pft] [--threads N (2)] \
[--seed N (1)] [--no-barriers]";

/// Published mean discounted returns and SEMs (VDPTag with barriers, 1 s per step).
const PUBLISHED: [(&str, f64, f64); 2] = [("pomcpow", 29.3, 0.8), ("pft", 27.2, 0.8)];

/// Options of the validation run.
#[derive(Debug, Clone)]
struct Options {
    episodes: usize,
    time_per_step: Duration,
    max_steps: usize,
    filter_particles: usize,
    planners: Vec<String>,
    threads: usize,
    seed: u64,
    barriers: bool,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            episodes: 100,
            time_per_step: Duration::from_millis(100),
            max_steps: 100,
            filter_particles: 100_000,
            planners: vec!["pomcpow".into(), "pft".into()],
            threads: 2,
            seed: 1,
            barriers: true,
        }
    }
}

fn parse(args: &[String]) -> Result<Options, String> {
    let mut o = Options::default();
    let mut it = args.iter();
    while let Some(flag) = it.next() {
        let mut value = || {
            it.next()
                .cloned()
                .ok_or_else(|| format!("{flag} needs a value\n{USAGE}"))
        };
        let num = |v: String, name: &str| -> Result<usize, String> {
            v.parse::<usize>()
                .map_err(|e| format!("invalid {name} = {v}: {e}"))
        };
        match flag.as_str() {
            "--episodes" => o.episodes = num(value()?, "episodes")?,
            "--max-steps" => o.max_steps = num(value()?, "max-steps")?,
            "--filter-particles" => o.filter_particles = num(value()?, "filter-particles")?,
            "--threads" => o.threads = num(value()?, "threads")?.max(1),
            "--seed" => o.seed = num(value()?, "seed")? as u64,
            "--time-per-step" => {
                let v = value()?;
                let t: f64 = v
                    .parse()
                    .map_err(|e| format!("invalid time-per-step = {v}: {e}"))?;
                if !(t.is_finite() && t > 0.0) {
                    return Err(format!("invalid time-per-step = {v}: must be > 0 seconds"));
                }
                o.time_per_step = Duration::from_secs_f64(t);
            }
            "--planners" => {
                o.planners = value()?.split(',').map(str::to_string).collect();
                if let Some(p) = o
                    .planners
                    .iter()
                    .find(|p| !["pomcpow", "pft"].contains(&p.as_str()))
                {
                    return Err(format!(
                        "invalid planners: unknown planner {p} (pomcpow, pft)"
                    ));
                }
            }
            "--no-barriers" => o.barriers = false,
            _ => return Err(format!("unknown option {flag}\n{USAGE}")),
        }
    }
    if o.episodes == 0 || o.max_steps == 0 || o.filter_particles == 0 {
        return Err("episodes, max-steps and filter-particles must be at least 1".into());
    }
    Ok(o)
}

/// Entry point of `cargo xtask validate`.
pub fn main(args: &[String]) -> Result<(), String> {
    match args.first().map(String::as_str) {
        Some("vdptag") => {
            let opts = parse(&args[1..])?;
            run(&opts)
        }
        _ => Err(USAGE.into()),
    }
}

/// The node-belief updater of PFT-DPW: a bootstrap particle filter with `m` particles that first
/// resamples a belief of more than `2 m` particles down to `m` (so the large real belief at the
/// root yields 10-particle children). A belief is terminal when all its particles are (as
/// POMDPs.jl's `GenerativeBeliefMDP`); the check stops at the first non-terminal particle.
#[derive(Debug, Clone)]
struct NodeFilter {
    inner: ParticleFilter<VdpTag2>,
    m: usize,
}

impl Updater for NodeFilter {
    type Model = VdpTag2;
    type Belief = ParticleBelief<TagState>;

    fn model(&self) -> &VdpTag2 {
        self.inner.model()
    }

    fn initial_belief<R: Rng + ?Sized>(&self, rng: &mut R) -> CoreResult<Self::Belief> {
        self.inner.initial_belief(rng)
    }

    fn update<R: Rng + ?Sized>(
        &self,
        b: &Self::Belief,
        a: &TagAction,
        o: &mdh_benchmarks::TagObservation,
        rng: &mut R,
    ) -> CoreResult<Update<Self::Belief>> {
        if b.len() > 2 * self.m {
            let small: Vec<TagState> = (0..self.m)
                .map(|_| self.inner.sample_state(b, rng))
                .collect();
            self.inner
                .update(&ParticleBelief::uniform(small), a, o, rng)
        } else {
            self.inner.update(b, a, o, rng)
        }
    }

    fn sample_state<R: Rng + ?Sized>(&self, b: &Self::Belief, rng: &mut R) -> StateOf<Self> {
        self.inner.sample_state(b, rng)
    }

    fn expectation<F: FnMut(&StateOf<Self>) -> f64>(&self, b: &Self::Belief, f: F) -> f64 {
        self.inner.expectation(b, f)
    }

    fn is_terminal(&self, b: &Self::Belief) -> bool {
        let m = self.model();
        b.particles().iter().all(|s| m.is_terminal(s))
    }
}

/// Weighted mean agent and target positions of a set of states.
fn mean_positions<'a>(
    items: impl Iterator<Item = (&'a TagState, f64)>,
) -> (Vector2<f64>, Vector2<f64>) {
    let (mut agent, mut target, mut total) = (Vector2::zeros(), Vector2::zeros(), 0.0);
    for (s, w) in items {
        agent += s.agent * w;
        target += s.target * w;
        total += w;
    }
    if total > 0.0 {
        (agent / total, target / total)
    } else {
        (agent, target)
    }
}

/// VDPTag2Experiments' `RootToNextMLFirst`: the root's first action heads (without looking) from
/// the mean agent position to the next noise-free position of the mean target; every other new
/// action is random.
#[derive(Debug, Clone, Copy, Default)]
struct RootToNextMlFirst;

impl PomcpowActionGenerator<VdpTag2> for RootToNextMlFirst {
    fn next_action<R: Rng + ?Sized>(
        &mut self,
        pomdp: &VdpTag2,
        belief: BeliefView<'_, TagState>,
        node: NodeInfo,
        rng: &mut R,
    ) -> TagAction {
        if node.is_root && node.children == 0 {
            let (mut agent, mut target, mut total) = (Vector2::zeros(), Vector2::zeros(), 0.0);
            belief.for_each(|s, w| {
                agent += s.agent * w;
                target += s.target * w;
                total += w;
            });
            if total > 0.0 {
                agent /= total;
                target /= total;
            }
            TagAction {
                look: false,
                angle: pomdp.ml_heading(agent, target),
            }
        } else {
            let s = *belief.sample(rng);
            pomdp.sample_action(&s, rng)
        }
    }
}

type PftMdp = MdhBmdp<NodeFilter>;

impl ActionGenerator<PftMdp> for RootToNextMlFirst {
    fn next_action<R: Rng + ?Sized>(
        &mut self,
        mdp: &PftMdp,
        b: &JointBelief<ParticleBelief<TagState>>,
        node: NodeInfo,
        rng: &mut R,
    ) -> TagAction {
        if node.is_root && node.children == 0 {
            let pb = &b.beliefs()[0];
            let (agent, target) =
                mean_positions(pb.particles().iter().zip(pb.weights().iter().copied()));
            TagAction {
                look: false,
                angle: mdp.updaters()[0].model().ml_heading(agent, target),
            }
        } else {
            mdp.sample_action(b, rng)
        }
    }
}

fn pomcpow_config(t: Duration) -> PomcpowConfig {
    PomcpowConfig {
        tree_queries: 1_000_000_000,
        max_time: Some(t),
        max_depth: 10,
        criterion: MaxUcb { c: 100.0 },
        k_action: 25.0,
        alpha_action: 1.0 / 20.0,
        k_observation: 6.0,
        alpha_observation: 1.0 / 100.0,
        ..Default::default()
    }
}

fn pft_config(t: Duration) -> DpwConfig {
    DpwConfig {
        tree_queries: 1_000_000_000,
        max_time: Some(t),
        depth: 10,
        exploration_constant: 90.0,
        k_action: 20.0,
        alpha_action: 1.0 / 20.0,
        k_state: 6.0,
        alpha_state: 1.0 / 55.0,
        enable_action_pw: true,
        ..Default::default()
    }
}

fn no_hypothesis_reward() -> Result<HypothesisReward, String> {
    let rule = DecisionRule::new(0.01, 1000).map_err(|e| e.to_string())?;
    HypothesisReward::new(HypothesisRewardKind::None, 0.0, rule).map_err(|e| e.to_string())
}

/// One episode's result.
#[derive(Debug, Clone, Copy)]
struct Episode {
    ret: f64,
    steps: usize,
    queries: u64,
    plan_time: Duration,
    tagged: bool,
}

/// Either planner, built per worker thread.
enum AnyPlanner {
    Pomcpow(Box<Pomcpow<VdpTag2, FoRollout<RandomPolicy>, RootToNextMlFirst>>),
    Pft(Box<Dpw<PftMdp, StateRollout<RandomPolicy>, RootToNextMlFirst>>),
}

impl AnyPlanner {
    fn new(name: &str, pomdp: &VdpTag2, t: Duration) -> Result<Self, String> {
        Ok(match name {
            "pomcpow" => Self::Pomcpow(Box::new(
                Pomcpow::new(pomdp.clone(), pomcpow_config(t), FoRollout(RandomPolicy))
                    .map_err(|e| e.to_string())?
                    .with_action_generator(RootToNextMlFirst),
            )),
            _ => {
                let inner = ParticleFilter::new(
                    pomdp.clone(),
                    ParticleFilterConfig {
                        particles: 10,
                        resample_threshold: 1.0,
                    },
                )
                .map_err(|e| e.to_string())?;
                let bmdp = MdhBmdp::new(
                    vec![NodeFilter { inner, m: 10 }],
                    vec![1.0],
                    no_hypothesis_reward()?,
                )
                .map_err(|e| e.to_string())?;
                Self::Pft(Box::new(
                    Dpw::new(bmdp, pft_config(t), StateRollout(RandomPolicy))
                        .map_err(|e| e.to_string())?
                        .with_action_generator(RootToNextMlFirst),
                ))
            }
        })
    }

    fn plan<R: Rng + ?Sized>(
        &mut self,
        b: &JointBelief<ParticleBelief<TagState>>,
        rng: &mut R,
    ) -> CoreResult<(TagAction, u64)> {
        match self {
            Self::Pomcpow(p) => {
                let pb = &b.beliefs()[0];
                let root = ParticleSet::weighted(pb.particles().to_vec(), pb.weights())?;
                let (a, info) = p.action(&root, rng)?;
                Ok((a, info.queries))
            }
            Self::Pft(p) => {
                let (a, info) = p.action(b, rng)?;
                Ok((a, info.queries))
            }
        }
    }
}

fn episode(
    planner: &mut AnyPlanner,
    pomdp: &VdpTag2,
    real: &MdhBmdp<ParticleFilter<VdpTag2>>,
    opts: &Options,
    seeds: [u64; 3],
) -> Result<Episode, String> {
    let mut world = rng_from_seed(seeds[0]);
    let mut plan_rng = rng_from_seed(seeds[1]);
    let mut filter_rng = rng_from_seed(seeds[2]);
    let mut s = pomdp.initial_state(&mut world);
    let mut b = real
        .initial_belief(&mut filter_rng)
        .map_err(|e| e.to_string())?;
    let gamma = pomdp.discount();
    let mut out = Episode {
        ret: 0.0,
        steps: 0,
        queries: 0,
        plan_time: Duration::ZERO,
        tagged: false,
    };
    let mut discount = 1.0;
    for _ in 0..opts.max_steps {
        if pomdp.is_terminal(&s) {
            break;
        }
        let start = Instant::now();
        let (a, q) = planner
            .plan(&b, &mut plan_rng)
            .map_err(|e| format!("planner failed: {e}"))?;
        out.plan_time += start.elapsed();
        out.queries += q;
        let t = pomdp.step(&s, &a, &mut world);
        out.ret += discount * t.reward;
        discount *= gamma;
        out.steps += 1;
        out.tagged |= pomdp.is_terminal(&t.next_state);
        b = real
            .update(&b, &a, &t.observation, &mut filter_rng)
            .map_err(|e| format!("real belief update failed: {e}"))?
            .0;
        s = t.next_state;
    }
    Ok(out)
}

fn mean_sem(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    if xs.len() < 2 {
        return (mean, f64::NAN);
    }
    let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

fn run(opts: &Options) -> Result<(), String> {
    let params = if opts.barriers {
        VdpTag2Params::with_barriers()
    } else {
        VdpTag2Params::default()
    };
    let pomdp = VdpTag2::new(params).map_err(|e| e.to_string())?;
    let real_filter = ParticleFilter::new(
        pomdp.clone(),
        ParticleFilterConfig {
            particles: opts.filter_particles,
            resample_threshold: 1.0,
        },
    )
    .map_err(|e| e.to_string())?;
    let real = MdhBmdp::new(vec![real_filter], vec![1.0], no_hypothesis_reward()?)
        .map_err(|e| e.to_string())?;
    println!(
        "VDPTag2 validation: {} episodes x <= {} steps, {:.3} s planning per step, barriers {}, \
         real belief: SIR with {} particles, {} threads, seed {}",
        opts.episodes,
        opts.max_steps,
        opts.time_per_step.as_secs_f64(),
        opts.barriers,
        opts.filter_particles,
        opts.threads,
        opts.seed
    );
    println!(
        "{:<9} {:>16} {:>18} {:>9} {:>7} {:>12} {:>11}",
        "planner",
        "ours mean+-SEM",
        "published (1 s)",
        "2 SEM ok",
        "tag %",
        "steps/ep",
        "queries/s"
    );
    for (pi, name) in opts.planners.iter().enumerate() {
        let next = AtomicUsize::new(0);
        let results: Mutex<Vec<(usize, Episode)>> = Mutex::new(Vec::new());
        let error: Mutex<Option<String>> = Mutex::new(None);
        let wall = Instant::now();
        std::thread::scope(|scope| {
            for _ in 0..opts.threads {
                scope.spawn(|| {
                    let mut planner = match AnyPlanner::new(name, &pomdp, opts.time_per_step) {
                        Ok(p) => p,
                        Err(e) => {
                            *error.lock().expect("lock") = Some(e);
                            return;
                        }
                    };
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= opts.episodes || error.lock().expect("lock").is_some() {
                            break;
                        }
                        let seeds = [0, 1, 2].map(|k| derive_seed(opts.seed, &[pi as u64, i as u64, k]));
                        match episode(&mut planner, &pomdp, &real, opts, seeds) {
                            Ok(ep) => {
                                eprintln!(
                                    "{name} episode {i}: return {:.2}, {} steps, {:.0} queries/step",
                                    ep.ret,
                                    ep.steps,
                                    ep.queries as f64 / ep.steps.max(1) as f64
                                );
                                results.lock().expect("lock").push((i, ep));
                            }
                            Err(e) => {
                                *error.lock().expect("lock") = Some(e);
                                break;
                            }
                        }
                    }
                });
            }
        });
        if let Some(e) = error.into_inner().expect("lock") {
            return Err(format!("{name}: {e}"));
        }
        let mut results = results.into_inner().expect("lock");
        results.sort_by_key(|(i, _)| *i);
        let returns: Vec<f64> = results.iter().map(|(_, e)| e.ret).collect();
        let (mean, sem) = mean_sem(&returns);
        let queries: u64 = results.iter().map(|(_, e)| e.queries).sum();
        let plan_s: f64 = results.iter().map(|(_, e)| e.plan_time.as_secs_f64()).sum();
        let steps: usize = results.iter().map(|(_, e)| e.steps).sum();
        let tags = results.iter().filter(|(_, e)| e.tagged).count();
        let (pub_mean, pub_sem) = PUBLISHED
            .iter()
            .find(|(n, _, _)| n == name)
            .map(|&(_, m, s)| (m, s))
            .unwrap_or((f64::NAN, f64::NAN));
        let ok =
            mean >= pub_mean || (pub_mean - mean) <= 2.0 * (sem * sem + pub_sem * pub_sem).sqrt();
        println!(
            "{:<9} {:>8.2} +- {:<5.2} {:>10.1} +- {:<4.1} {:>9} {:>7.1} {:>12.1} {:>11.0}",
            name,
            mean,
            sem,
            pub_mean,
            pub_sem,
            if ok { "yes" } else { "no" },
            100.0 * tags as f64 / results.len() as f64,
            steps as f64 / results.len() as f64,
            queries as f64 / plan_s,
        );
        eprintln!(
            "{name}: {} episodes in {:.1} s wall",
            results.len(),
            wall.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
