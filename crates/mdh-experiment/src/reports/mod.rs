//! What is made of an experiment's runs: [`results`] (summaries, tables, the comparison with
//! published results, the statistics they use), [`plots`] (SVG charts of one folder) and
//! [`figures`] (the sweep panels of any folder and comparisons across folders). They read specs
//! and records and write text; they run nothing.

pub mod figures;
pub mod plots;
pub mod results;
