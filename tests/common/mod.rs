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

/// Writes `text` as a study into a fresh temp directory, runs `oilfilm run` on it and
/// returns the output directory (panics with stderr if the run fails).
pub fn run_study(text: &str, tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("oilfilm-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let study = dir.join(format!("{tag}.toml"));
    std::fs::write(&study, text).unwrap();
    let out = dir.join("out");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_oilfilm")).args(["run", study.to_str().unwrap(), "--out", out.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

/// Reads a Parquet table written by a run.
pub fn read(path: &std::path::Path) -> polars::prelude::DataFrame {
    use polars::prelude::*;
    ParquetReader::new(std::fs::File::open(path).unwrap()).finish().unwrap()
}

/// `studies/hrc_flexible.toml` (case II and case III of the compressor, two bearings) on a
/// coarse 36×9 grid with 180 steps per cycle; `film_extra` goes after the grid line.
pub fn hrc_flexible_coarse(film_extra: &str, name: &str) -> oilfilm::run::Plan {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/studies/hrc_flexible.toml")).unwrap();
    let text = text.replace("grid = \"90x21\"", &format!("grid = \"36x9\"\n{film_extra}")).replace("steps_per_cycle = 720", "steps_per_cycle = 180\n# Fixed steps, fresh Jacobian: the GPU-vs-CPU and noise oracles compare the same steps and\n# iterations (adaptive steps and Broyden's refreshes follow the forces' last bits).\nsteps = \"fixed\"\njacobian = \"fresh\"");
    oilfilm::run::Plan::from_str_named(&text, name).unwrap()
}
