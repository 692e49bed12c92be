//! The factored MM-PF on VDPTrack (one particle set per object and hypothesis): looks at objects 1
//! and 2 leave the hypothesis probabilities exactly at the prior under common random numbers, and
//! looks at the object of interest move them towards the truth.

use mdh_belief::{ParticleFilterConfig, mm_factored_pf};
use mdh_core::{
    DecisionRule, HypothesisReward, HypothesisRewardKind, Pomdp, derive_seed, rng_from_seed,
};
use vdptrack::{PAPER_OOI_MUS, VdpTrack, VdpTrackParams};

#[test]
fn only_looks_at_the_ooi_move_the_hypothesis_probabilities() {
    let models = VdpTrack::hypotheses(&VdpTrackParams::table1(), &PAPER_OOI_MUS).unwrap();
    let rule = DecisionRule::new(0.2, 30).unwrap();
    let reward = HypothesisReward::new(HypothesisRewardKind::None, 0.0, rule).unwrap();
    let config = ParticleFilterConfig {
        particles: 150,
        resample_threshold: 0.5,
    };
    let mdp = mm_factored_pf(models.clone(), config, vec![1.0 / 3.0; 3], reward)
        .unwrap()
        .with_common_random_numbers(true);
    let mut correct = 0;
    let episodes = 6;
    for ep in 0..episodes {
        let truth = ep % 3;
        let model = &models[truth];
        let mut rng = rng_from_seed(derive_seed(3, &[ep as u64]));
        let mut s = model.initial_state(&mut rng);
        let mut b = mdp.initial_belief(&mut rng).unwrap();
        // 15 steps looking at objects 1 and 2 in turn: no information about object 3's mu.
        for t in 0..15 {
            let a = t % 2;
            let tr = model.step(&s, &a, &mut rng);
            let (bn, info) = mdp.update(&b, &a, &tr.observation, &mut rng).unwrap();
            assert!(info.recoveries.is_empty());
            let p = bn.hypothesis_probs();
            assert!(
                p.iter().all(|x| (x - 1.0 / 3.0).abs() < 1e-9),
                "episode {ep}, step {t}: b_H moved to {p:?} without a look at the OOI"
            );
            b = bn;
            s = tr.next_state;
        }
        // Then 15 looks at the OOI.
        for _ in 0..15 {
            let tr = model.step(&s, &2, &mut rng);
            b = mdp.update(&b, &2, &tr.observation, &mut rng).unwrap().0;
            s = tr.next_state;
        }
        let p = b.hypothesis_probs();
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        correct += usize::from(p[truth] > 0.5);
    }
    // 15 looks separate the hypotheses in the drift example's measurement (55 of 60 decisions
    // correct after the looks start); at least 5 of 6 here.
    assert!(
        correct >= 5,
        "the truth leads in only {correct} of {episodes} episodes"
    );
}
