//! The `serde` feature: parameters round-trip through JSON, reject unknown fields and default
//! missing ones to the Table 1 preset.
#![cfg(feature = "serde")]

use vdptrack::{NoiseRule, VdpTrackParams};

#[test]
fn params_round_trip_and_reject_unknown_fields() {
    let p = VdpTrackParams {
        noise_rule: NoiseRule::PerSubstep,
        ..VdpTrackParams::box05()
    };
    let json = serde_json::to_string(&p).unwrap();
    assert!(json.contains("\"noise_rule\":\"per_substep\""), "{json}");
    let back: VdpTrackParams = serde_json::from_str(&json).unwrap();
    assert_eq!(back, p);

    let partial: VdpTrackParams =
        serde_json::from_str(r#"{"initial_box": [-0.5, 0.0], "dt": 0.05, "substeps": 2}"#).unwrap();
    assert_eq!(partial, VdpTrackParams::box05());

    let err = serde_json::from_str::<VdpTrackParams>(r#"{"dtt": 0.05}"#).unwrap_err();
    assert!(err.to_string().contains("dtt"), "{err}");
    let err = serde_json::from_str::<VdpTrackParams>(r#"{"noise_rule": "sometimes"}"#).unwrap_err();
    assert!(err.to_string().contains("sometimes"), "{err}");
}
