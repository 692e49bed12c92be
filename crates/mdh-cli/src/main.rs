//! The `mdh` command line (placeholder: arrives with its issue).
fn main() {}
