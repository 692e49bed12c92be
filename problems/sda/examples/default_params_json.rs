//! Prints `SdaParams::default()` as JSON (the `sda` block of an orchestrator config).
//!
//! `cargo run -p sda --features serde --example default_params_json`

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let p = sda::SdaParams::default();
    p.validate()?;
    println!("{}", serde_json::to_string_pretty(&p)?);
    Ok(())
}
