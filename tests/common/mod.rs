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

/// A small compressor hybrid sweep (thesis §6.1 bearing, coarse grid and steps): two speeds ×
/// (conventional + layouts a, b × one constant-pressure rule per entry of `p_mpa`).
pub fn compressor_sweep(name: &str, p_mpa: &[f64]) -> String {
    let rules: Vec<String> = p_mpa.iter().map(|p| format!("{{ kind = \"constant\", p_mpa = {p:.1} }}")).collect();
    format!(
        r#"
[study]
name = "{name}"
[machine]
preset = "compressor"
speed_rpm = [2400, 2980]
[bearing]
radius_m = 0.008
width_m = 0.012
clearance_m = 15e-6
viscosity_pa_s = 0.005
[film]
grid = "36x9"
[integration]
steps_per_cycle = 180
[hybrid]
land_ratio = 0.2
orifice_diameter_m = 1.5e-3
orifice_length_m = 20e-3
layouts = [ {{ name = "a", angles_deg = [180] }}, {{ name = "b", angles_deg = [90, 270] }} ]
rules = [ {} ]
"#,
        rules.join(", ")
    )
}
