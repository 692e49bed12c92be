//! `cargo xtask experiment` (placeholder: arrives with its issue).

/// Entry point of `cargo xtask experiment`.
pub fn main(_args: &[String]) -> Result<(), String> {
    Err("not implemented yet".into())
}
