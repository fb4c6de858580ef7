//! The command line as a user meets it.
use std::process::Command;

fn oilfilm(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_oilfilm")).args(args).output().expect("run oilfilm")
}

#[test]
fn static_json_has_the_documented_keys_and_matches_raimondi_boyd() {
    let out = oilfilm(&["static", "--ld", "1", "--eps", "0.6", "--cavitation", "reynolds", "--solver", "lu", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in ["sommerfeld", "attitude_deg", "friction_variable", "p_over_pmax", "flow_variable", "side_flow_ratio", "iterations", "residual"] {
        assert!(v.get(k).is_some(), "missing key {k}: {v}");
    }
    let s = v["sommerfeld"].as_f64().unwrap();
    assert!((s / 0.121 - 1.0).abs() < 0.03, "S = {s}");
}

#[test]
fn static_with_an_injecting_orifice_reports_its_flow() {
    let out = oilfilm(&["static", "--ld", "0.75", "--eps", "0.5", "--orifice", "200:0.5:3:25:5"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("orifice 0: injected flow"), "{text}");
}

#[test]
fn bad_input_gives_a_clear_error_and_nonzero_exit() {
    for (args, needle) in [
        (vec!["static", "--ld", "1", "--eps", "1.2"], "eps = 1.2 is out of range"),
        (vec!["static", "--ld=-1", "--eps", "0.5"], "--ld = -1 is out of range"),
        (vec!["static", "--ld", "1", "--eps", "0.5", "--grid", "91x21"], "n_theta = 91"),
        (vec!["static", "--ld", "1", "--eps", "0.5", "--cavitation", "jfo"], "not one of: gumbel, reynolds"),
        (vec!["static", "--ld", "1", "--eps", "0.5", "--orifice", "200:0.01:3:25:5"], "orifices[0].z_m"),
    ] {
        let out = oilfilm(&args);
        assert!(!out.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: stderr was: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}
