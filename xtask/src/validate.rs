//! `cargo xtask validate vdptag`: runs POMCPOW and PFT-DPW on VDPTag2 (cardinal barriers by
//! default) with a fixed planning time per step, the real belief tracked by a large SIR particle
//! filter, and prints the mean discounted return +- SEM beside the published numbers
//! (Sunberg & Kochenderfer 2018, 1 s per step in Julia, 1,000 episodes of at most 100 steps),
//! together with the tree queries per second.
//!
//! Settings follow the authors' script (`icaps_2018/vdpbarrier_table.jl`; the numbers are
//! `mdh_benchmarks::published`): POMCPOW with a random rollout on the state; PFT-DPW on the
//! particle belief MDP with small node beliefs (a root belief larger than twice their size is
//! first resampled down, as their `ObsAdaptiveParticleFilter`) and a random rollout from a
//! sampled state; both propose "next ML heading" as the root's first action and random actions
//! after that.
//!
//! Episodes run through mdh-sim's loop (`simulate`, with the real belief as the updater and an
//! observer that records the return) on its runner (`execute`: seeds `derive_seed(seed, [planner,
//! episode])`, a rayon pool); means and SEMs are mdh-experiment's `MeanSem`.

use mdh_belief::{ParticleBelief, ParticleFilter, ParticleFilterConfig};
use mdh_benchmarks::{TagAction, TagState, VdpTag2, VdpTag2Params, published};
use mdh_core::{
    DecisionRule, HypothesisReward, HypothesisRewardKind, JointBelief, MdhBmdp, Mdp, PlanInfo,
    Planner, Pomdp, RandomPolicy, Result as CoreResult, StateOf, StateRollout, Update, Updater,
};
use mdh_experiment::MeanSem;
use mdh_planner::{
    ActionGenerator, BeliefView, Dpw, DpwConfig, FoRollout, MaxUcb, NodeInfo, ParticleSet, Pomcpow,
    PomcpowConfig,
};
use mdh_sim::{EpisodeEnd, EpisodeSetup, Observer, SimError, Step, Unit};
use nalgebra::Vector2;
use rand::Rng;
use std::time::{Duration, Instant};

/// Published mean discounted returns and SEMs (VDPTag with barriers, 1 s per step).
const PUBLISHED: [(VdpTagPlanner, f64, f64); 2] = [
    (VdpTagPlanner::Pomcpow, 29.3, 0.8),
    (VdpTagPlanner::Pft, 27.2, 0.8),
];

/// `cargo xtask validate ...`.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum Validate {
    /// POMCPOW and PFT-DPW on VDPTag2 beside the published numbers.
    Vdptag(Options),
}

/// The planners of the validation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum VdpTagPlanner {
    /// POMCPOW on the particle belief.
    Pomcpow,
    /// PFT-DPW on the particle belief MDP.
    Pft,
}

impl VdpTagPlanner {
    /// The name in the table (and on the command line).
    fn name(self) -> &'static str {
        match self {
            Self::Pomcpow => "pomcpow",
            Self::Pft => "pft",
        }
    }
}

/// Options of the validation run.
#[derive(Debug, Clone, clap::Args)]
pub struct Options {
    /// Episodes per planner.
    #[arg(long, default_value_t = 100, value_parser = at_least_one)]
    episodes: usize,
    /// Planning time per step, in seconds (> 0).
    #[arg(long = "time-per-step", default_value = "0.1", value_parser = positive_seconds)]
    time_per_step: Duration,
    /// Step limit per episode.
    #[arg(long = "max-steps", default_value_t = 100, value_parser = at_least_one)]
    max_steps: usize,
    /// Particles of the real belief's SIR filter.
    #[arg(long = "filter-particles", default_value_t = 100_000, value_parser = at_least_one)]
    filter_particles: usize,
    /// The planners to run, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [VdpTagPlanner::Pomcpow, VdpTagPlanner::Pft])]
    planners: Vec<VdpTagPlanner>,
    /// Worker threads (at least 1).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Master seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// VDPTag2 without its cardinal barriers.
    #[arg(long = "no-barriers")]
    no_barriers: bool,
}

/// A count of at least 1.
fn at_least_one(v: &str) -> Result<usize, String> {
    match v.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        Ok(_) => Err("must be at least 1".into()),
        Err(e) => Err(e.to_string()),
    }
}

/// A time in seconds, finite and > 0.
fn positive_seconds(v: &str) -> Result<Duration, String> {
    let t: f64 = v.parse().map_err(|e| format!("{e}"))?;
    if !(t.is_finite() && t > 0.0) {
        return Err("must be > 0 seconds".into());
    }
    Ok(Duration::from_secs_f64(t))
}

/// Entry point of `cargo xtask validate`.
pub fn main(v: Validate) -> Result<(), String> {
    match v {
        Validate::Vdptag(opts) => run(&opts),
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

impl ActionGenerator<VdpTag2, BeliefView<'_, TagState>> for RootToNextMlFirst {
    type Action = TagAction;

    fn next_action<R: Rng + ?Sized>(
        &mut self,
        pomdp: &VdpTag2,
        belief: &BeliefView<'_, TagState>,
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

impl ActionGenerator<PftMdp, JointBelief<ParticleBelief<TagState>>> for RootToNextMlFirst {
    type Action = TagAction;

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

/// POMCPOW with the published settings and `t` of planning per step.
fn pomcpow_config(t: Duration) -> PomcpowConfig {
    let p = published::POMCPOW;
    PomcpowConfig {
        tree_queries: 1_000_000_000,
        max_time: Some(t),
        max_depth: published::DEPTH,
        criterion: MaxUcb { c: p.c },
        k_action: p.k_action,
        alpha_action: p.alpha_action,
        k_observation: p.k_observation,
        alpha_observation: p.alpha_observation,
        ..Default::default()
    }
}

/// PFT-DPW with the published settings and `t` of planning per step.
fn pft_config(t: Duration) -> DpwConfig {
    let p = published::PFT;
    DpwConfig {
        tree_queries: 1_000_000_000,
        max_time: Some(t),
        depth: published::DEPTH,
        exploration_constant: p.c,
        k_action: p.k_action,
        alpha_action: p.alpha_action,
        k_state: p.k_state,
        alpha_state: p.alpha_state,
        enable_action_pw: true,
        ..Default::default()
    }
}

/// One episode's result.
#[derive(Debug, Clone, Copy, Default)]
struct Episode {
    ret: f64,
    steps: usize,
    queries: u64,
    plan_time: Duration,
    tagged: bool,
}

type RealBelief = MdhBmdp<ParticleFilter<VdpTag2>>;

/// Records an episode's planning effort and whether the target was tagged (the return and the
/// step count come from the loop's [`EpisodeEnd`]).
impl Observer<VdpTag2, RealBelief> for Episode {
    fn on_step(&mut self, step: &Step<'_, VdpTag2, RealBelief>) -> Result<(), SimError> {
        self.queries += step.plan.queries;
        self.plan_time += step.plan.elapsed;
        Ok(())
    }
    fn on_end(
        &mut self,
        end: &EpisodeEnd,
        _: &JointBelief<ParticleBelief<TagState>>,
    ) -> Result<(), SimError> {
        self.ret = end.discounted_reward;
        self.steps = end.steps;
        self.tagged = end.terminal;
        Ok(())
    }
}

/// Either planner, as a [`Planner`] of the real joint belief.
enum AnyPlanner {
    Pomcpow(Box<Pomcpow<VdpTag2, FoRollout<RandomPolicy>, RootToNextMlFirst>>),
    Pft(Box<Dpw<PftMdp, StateRollout<RandomPolicy>, RootToNextMlFirst>>),
}

impl AnyPlanner {
    fn new(planner: VdpTagPlanner, pomdp: &VdpTag2, t: Duration) -> CoreResult<Self> {
        Ok(match planner {
            VdpTagPlanner::Pomcpow => Self::Pomcpow(Box::new(
                Pomcpow::new(pomdp.clone(), pomcpow_config(t), FoRollout(RandomPolicy))?
                    .with_action_generator(RootToNextMlFirst),
            )),
            VdpTagPlanner::Pft => {
                let m = published::PFT.node_particles;
                let inner = ParticleFilter::new(
                    pomdp.clone(),
                    ParticleFilterConfig {
                        particles: m,
                        resample_threshold: 1.0,
                    },
                )?;
                let bmdp = MdhBmdp::new(
                    vec![NodeFilter { inner, m }],
                    vec![1.0],
                    no_hypothesis_reward()?,
                )?;
                Self::Pft(Box::new(
                    Dpw::new(bmdp, pft_config(t), StateRollout(RandomPolicy))?
                        .with_action_generator(RootToNextMlFirst),
                ))
            }
        })
    }
}

impl Planner for AnyPlanner {
    type Belief = JointBelief<ParticleBelief<TagState>>;
    type Action = TagAction;

    fn action<R: Rng + ?Sized>(
        &mut self,
        b: &Self::Belief,
        rng: &mut R,
    ) -> CoreResult<(TagAction, PlanInfo<TagAction>)> {
        match self {
            Self::Pomcpow(p) => {
                let pb = &b.beliefs()[0];
                let root = ParticleSet::weighted(pb.particles().to_vec(), pb.weights())?;
                p.action(&root, rng)
            }
            Self::Pft(p) => p.action(b, rng),
        }
    }
}

fn no_hypothesis_reward() -> CoreResult<HypothesisReward> {
    let rule = DecisionRule::new(0.01, 1000)?;
    Ok(HypothesisReward::new(
        HypothesisRewardKind::None,
        0.0,
        rule,
    )?)
}

fn run(opts: &Options) -> Result<(), String> {
    let params = if !opts.no_barriers {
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
    let real = MdhBmdp::new(
        vec![real_filter],
        vec![1.0],
        no_hypothesis_reward().map_err(|e| e.to_string())?,
    )
    .map_err(|e| e.to_string())?;
    println!(
        "VDPTag2 validation: {} episodes x <= {} steps, {:.3} s planning per step, barriers {}, \
         real belief: SIR with {} particles, {} threads, seed {}",
        opts.episodes,
        opts.max_steps,
        opts.time_per_step.as_secs_f64(),
        !opts.no_barriers,
        opts.filter_particles,
        opts.threads.max(1),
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
    let threads = opts.threads.max(1);
    for (pi, &planner) in opts.planners.iter().enumerate() {
        let name = planner.name();
        let wall = Instant::now();
        // One unit per episode; the planner index is the unit's "point", so each planner's
        // episodes have their own seeds.
        let units: Vec<Unit> = (0..opts.episodes)
            .map(|run| Unit { point: pi, run })
            .collect();
        let episode = |u: Unit| -> Result<Episode, SimError> {
            let mut planner = AnyPlanner::new(planner, &pomdp, opts.time_per_step)?;
            let setup = EpisodeSetup {
                seed: mdh_sim::unit_seed(opts.seed, u),
                max_steps: opts.max_steps,
            };
            let mut ep = Episode::default();
            mdh_sim::simulate(&pomdp, &real, &mut planner, &setup, &mut ep)?;
            Ok(ep)
        };
        let mut log = EpisodeLog(name);
        let mut indexed = mdh_sim::Collector::<Episode>::default();
        mdh_sim::execute(&units, threads, episode, &mut [&mut log, &mut indexed])
            .map_err(|e| format!("{name}: {e}"))?;
        let episodes = indexed.into_sorted();
        let returns: Vec<f64> = episodes.iter().map(|e| e.ret).collect();
        let m = MeanSem::of(&returns);
        let queries: u64 = episodes.iter().map(|e| e.queries).sum();
        let plan_s: f64 = episodes.iter().map(|e| e.plan_time.as_secs_f64()).sum();
        let steps: usize = episodes.iter().map(|e| e.steps).sum();
        let tags = episodes.iter().filter(|e| e.tagged).count();
        let (pub_mean, pub_sem) = PUBLISHED
            .iter()
            .find(|(p, _, _)| *p == planner)
            .map(|&(_, m, s)| (m, s))
            .unwrap_or((f64::NAN, f64::NAN));
        let ok = m.mean >= pub_mean
            || (pub_mean - m.mean) <= 2.0 * (m.sem * m.sem + pub_sem * pub_sem).sqrt();
        println!(
            "{:<9} {:>8.2} +- {:<5.2} {:>10.1} +- {:<4.1} {:>9} {:>7.1} {:>12.1} {:>11.0}",
            name,
            m.mean,
            m.sem,
            pub_mean,
            pub_sem,
            if ok { "yes" } else { "no" },
            100.0 * tags as f64 / episodes.len() as f64,
            steps as f64 / episodes.len() as f64,
            queries as f64 / plan_s,
        );
        eprintln!(
            "{name}: {} episodes in {:.1} s wall",
            episodes.len(),
            wall.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// Prints each finished episode on stderr.
struct EpisodeLog<'a>(&'a str);

impl mdh_sim::RunObserver<Episode, SimError> for EpisodeLog<'_> {
    fn on_run(&mut self, u: Unit, ep: &Episode) -> Result<(), SimError> {
        eprintln!(
            "{} episode {}: return {:.2}, {} steps, {:.0} queries/step",
            self.0,
            u.run,
            ep.ret,
            ep.steps,
            ep.queries as f64 / ep.steps.max(1) as f64
        );
        Ok(())
    }
}
