//! Shared pieces of the integration tests.
#![allow(dead_code)]

/// The head of a study file for the thesis engine's main bearing (Table 6.3, μ = 0.005 Pa·s:
/// see studies/ice_chl.toml), up to and including the `[film]` header: callers append their
/// film keys and the sections that follow.
pub fn engine_head(name: &str, speed_rpm: &str) -> String {
    format!(
        r#"
[study]
name = "{name}"
[machine]
preset = "engine"
speed_rpm = {speed_rpm}
[bearing]
radius_m = 0.030
width_m = 0.045
clearance_m = 30e-6
viscosity_pa_s = 0.005
[film]
"#
    )
}
