//! What the VDPTrack examples share: the DPW settings of `configs/vdptrack.json`.

use mdh_planner::DpwConfig;

/// DPW at the Table 1 settings of `configs/vdptrack.json` (1,000 queries, depth 20, c 20,
/// k_state 2, alpha_state 0.1), so the examples measure the shipped planner.
pub fn table1_dpw() -> DpwConfig {
    DpwConfig {
        tree_queries: 1000,
        depth: 20,
        exploration_constant: 20.0,
        k_state: 2.0,
        alpha_state: 0.1,
        ..DpwConfig::default()
    }
}
