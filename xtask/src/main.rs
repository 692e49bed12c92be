//! `cargo xtask`: long jobs (experiments, validation) kept out of the test suite.
fn main() {}
