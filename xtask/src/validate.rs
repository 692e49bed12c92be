//! `cargo xtask validate` (placeholder: arrives with its issue).

/// Entry point of `cargo xtask validate`.
pub fn main(_args: &[String]) -> Result<(), String> {
    Err("not implemented yet".into())
}
