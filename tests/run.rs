//! `oilfilm run` end to end: a study file in, Parquet tables out, read back with polars.
use polars::prelude::*;
use std::process::Command;

const STUDY: &str = r#"
[study]
name = "mini"
[machine]
preset = "engine"
speed_rpm = [2400, 3000]
[bearing]
radius_m = 0.030
width_m = 0.045
clearance_m = 30e-6
viscosity_pa_s = 0.05
[film]
model = "finite"
grid = "40x9"
[integration]
steps_per_cycle = 360
"#;

fn read(path: &std::path::Path) -> DataFrame {
    ParquetReader::new(std::fs::File::open(path).unwrap()).finish().unwrap()
}

#[test]
fn run_writes_summary_and_timeseries_parquet() {
    let dir = std::env::temp_dir().join(format!("oilfilm-run-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let study = dir.join("mini.toml");
    std::fs::write(&study, STUDY).unwrap();
    let out = dir.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_oilfilm")).args(["run", study.to_str().unwrap(), "--out", out.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = read(&out.join("summary.parquet"));
    assert_eq!(s.height(), 2);
    for c in ["candidate_id", "label", "speed_rpm", "status", "error", "h_min_um", "h_min_crank_deg", "p_max_mpa", "p_max_crank_deg",
              "film_force_max_n", "friction_power_w", "vrms_mm_s", "cycles", "film_solves", "wall_s"] {
        assert!(s.column(c).is_ok(), "summary lacks {c}");
    }
    let status = s.column("status").unwrap().str().unwrap().get(0).unwrap().to_string();
    assert_eq!(status, "ok", "{s}");
    let t = read(&out.join("timeseries.parquet"));
    assert_eq!(t.height(), 2 * 360);
    for c in ["candidate_id", "crank_deg", "x_um", "y_um", "eccentricity_ratio", "attitude_deg", "h_min_um", "p_max_mpa",
              "film_force_x_n", "film_force_y_n", "film_force_n", "friction_power_w"] {
        assert!(t.column(c).is_ok(), "timeseries lacks {c}");
    }
    let crank = t.column("crank_deg").unwrap().f64().unwrap();
    assert!(crank.max().unwrap() <= 720.0 && crank.min().unwrap() >= 0.0);
}

#[test]
fn bad_study_names_file_line_field_value_and_range() {
    let dir = std::env::temp_dir().join(format!("oilfilm-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let study = dir.join("bad.toml");
    std::fs::write(&study, STUDY.replace("clearance_m = 30e-6", "clearance_m = 0.5")).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_oilfilm")).args(["validate", study.to_str().unwrap()]).output().unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("bad.toml:10: bearing.clearance_m = 0.5 is out of range"), "{e}");
}

#[test]
fn bundled_studies_validate() {
    for f in ["studies/ice_chl.toml", "studies/hrc_chl.toml"] {
        let p = concat!(env!("CARGO_MANIFEST_DIR"), "/").to_string() + f;
        oilfilm::study::Study::from_file(std::path::Path::new(&p)).unwrap_or_else(|e| panic!("{f}: {e}"));
    }
}
