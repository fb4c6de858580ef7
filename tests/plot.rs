//! `oilfilm plot` and `oilfilm report`: every plot kind renders an image of the requested
//! size from the results of a tiny study run here; bad requests fail with a clear message.
use oilfilm::plot::{LabelBox, NO_FIELDS, OrificeMark, PlotError, PlotKind, PlotRequest, candidate_orifices, hybrid_orifice_marks, place_labels, plot, render_pressure_field, render_sweep};
use oilfilm::plot::{SweepLayout, format_number, robust_range, sweep_layout};
use oilfilm::results::{Row, to_frame, write_parquet};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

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
viscosity_pa_s = 0.005
[film]
model = "finite"
grid = "40x9"
[integration]
steps_per_cycle = 360
"#;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("oilfilm-plot-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn oilfilm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_oilfilm")).args(args).output().unwrap()
}

/// Results of the tiny study, run once for all tests.
fn results() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = tmp("run");
        let study = d.join("mini.toml");
        std::fs::write(&study, STUDY).unwrap();
        let out = d.join("out");
        let o = oilfilm(&["run", study.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out
    })
}

fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{} is not a PNG", path.display());
    assert_eq!(&b[12..16], b"IHDR");
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    (be(16), be(20))
}

/// A PNG that is not blank: decodes to more than a handful of distinct colours is more than
/// we can check without a decoder, so check that it is larger than an empty white image.
fn assert_png(path: &Path, w: u32, h: u32) {
    assert_eq!(png_size(path), (w, h), "{}", path.display());
    let len = std::fs::metadata(path).unwrap().len();
    assert!(len > 8_000, "{} is only {len} bytes: blank?", path.display());
}

fn ok(o: &Output) {
    assert!(o.status.success(), "stdout: {}\nstderr: {}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
}

fn fails_with(o: &Output, needles: &[&str]) {
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "expected failure, got success; stderr: {e}");
    for n in needles {
        assert!(e.contains(n), "stderr lacks {n:?}: {e}");
    }
    assert!(!e.contains("panicked"), "{e}");
}

#[test]
fn every_time_series_kind_renders_png_of_requested_size() {
    let dir = results();
    let out = tmp("kinds");
    for kind in ["orbit", "hmin", "pmax", "forces", "power"] {
        let f = out.join(format!("{kind}.png"));
        ok(&oilfilm(&["plot", dir.to_str().unwrap(), "--kind", kind, "-o", f.to_str().unwrap(), "--width", "640", "--height", "480"]));
        assert_png(&f, 640, 480);
    }
}

#[test]
fn default_output_is_dir_kind_png_and_size_1200x800() {
    let d = tmp("default");
    for f in ["summary.parquet", "timeseries.parquet"] {
        std::fs::copy(results().join(f), d.join(f)).unwrap();
    }
    let o = oilfilm(&["plot", d.to_str().unwrap(), "--kind", "hmin"]);
    ok(&o);
    assert_png(&d.join("hmin.png"), 1200, 800);
}

#[test]
fn svg_output_carries_axis_labels_and_legend() {
    let f = tmp("svg").join("orbit.svg");
    ok(&oilfilm(&["plot", results().to_str().unwrap(), "--kind", "orbit", "--candidate", "0", "1", "-o", f.to_str().unwrap(), "--width", "900", "--height", "700"]));
    let s = std::fs::read_to_string(&f).unwrap();
    assert!(s.contains("width=\"900\"") && s.contains("height=\"700\""), "{}", &s[..300.min(s.len())]);
    for t in ["x, µm", "y, µm", "mini 2400 rpm", "mini 3000 rpm", "clearance circle, c = 30.0 µm", "90°", "630°"] {
        assert!(s.contains(t), "SVG lacks {t:?}");
    }
    let f = tmp("svg").join("hmin.svg");
    ok(&oilfilm(&["plot", results().to_str().unwrap(), "--kind", "hmin", "-o", f.to_str().unwrap()]));
    let s = std::fs::read_to_string(&f).unwrap();
    for t in ["crank angle θc, °", "h_min, µm", "720"] {
        assert!(s.contains(t), "SVG lacks {t:?}");
    }
}

#[test]
fn unknown_candidate_is_a_clear_error() {
    let f = tmp("bad").join("x.png");
    let o = oilfilm(&["plot", results().to_str().unwrap(), "--kind", "hmin", "--candidate", "7", "-o", f.to_str().unwrap()]);
    fails_with(&o, &["unknown candidate id 7", "0, 1"]);
    assert!(!f.exists());
}

#[test]
fn injector_without_injector_columns_names_them() {
    let o = oilfilm(&["plot", results().to_str().unwrap(), "--kind", "injector", "-o", tmp("bad").join("i.png").to_str().unwrap()]);
    fails_with(&o, &["plot 'injector' needs column(s)", "needle_lift_um", "piezo_disp_um", "p_inj_mpa_<row>", "timeseries.parquet"]);
}

#[test]
fn pressure_without_fields_says_so() {
    let o = oilfilm(&["plot", results().to_str().unwrap(), "--kind", "pressure", "-o", tmp("bad").join("p.png").to_str().unwrap()]);
    fails_with(&o, &[NO_FIELDS, "fields.parquet"]);
}

#[test]
fn sweep_without_power_saving_names_the_column() {
    let o = oilfilm(&["plot", results().to_str().unwrap(), "--kind", "sweep", "--x", "speed_rpm", "-o", tmp("bad").join("s.png").to_str().unwrap()]);
    fails_with(&o, &["plot 'sweep' needs column(s) power_saving_w", "summary.parquet"]);
}

#[test]
fn other_bad_requests() {
    let d = results().to_str().unwrap();
    fails_with(&oilfilm(&["plot", d, "--kind", "hmin", "-o", tmp("bad").join("x.jpg").to_str().unwrap()]), &["unsupported output format"]);
    fails_with(&oilfilm(&["plot", d, "--kind", "waterfall"]), &["unknown plot kind 'waterfall'"]);
    fails_with(&oilfilm(&["plot", d, "--kind", "hmin", "--width", "5", "-o", tmp("bad").join("x.png").to_str().unwrap()]), &["out of range"]);
    let empty = tmp("empty");
    fails_with(&oilfilm(&["plot", empty.to_str().unwrap(), "--kind", "hmin"]), &["summary.parquet: not found"]);
    fails_with(&oilfilm(&["report", empty.to_str().unwrap()]), &["summary.parquet: not found"]);
}

/// A synthetic (Θ, z) field: a positive pressure lobe and an injection peak.
fn synthetic_field(nt: usize, nz: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let theta: Vec<f64> = (0..nt).map(|j| 360.0 * j as f64 / (nt - 1) as f64).collect();
    let z: Vec<f64> = (0..nz).map(|k| 45.0 * k as f64 / (nz - 1) as f64).collect();
    let mut p = vec![0.0; nt * nz];
    for k in 0..nz {
        for j in 0..nt {
            let axial = (std::f64::consts::PI * z[k] / 45.0).sin();
            let lobe = ((theta[j] - 200.0).to_radians().cos()).max(0.0).powi(3);
            let jet = 5.0 * (-((theta[j] - 90.0) / 8.0).powi(2) - ((z[k] - 22.5) / 4.0).powi(2)).exp();
            p[k * nt + j] = 40.0 * axial * lobe + jet;
        }
    }
    (theta, z, p)
}

#[test]
fn pressure_field_renderer_draws_map_colour_bar_and_orifices() {
    let (t, z, p) = synthetic_field(91, 21);
    let orifices = [OrificeMark { theta_deg: 90.0, z_mm: 22.5, diameter_mm: 3.0 }];
    let d = tmp("field");
    let f = d.join("field.png");
    render_pressure_field(&t, &z, &p, &orifices, "synthetic field", &f, 1000, 600).unwrap();
    assert_png(&f, 1000, 600);
    let s = d.join("field.svg");
    render_pressure_field(&t, &z, &p, &orifices, "synthetic field", &s, 1000, 600).unwrap();
    let svg = std::fs::read_to_string(&s).unwrap();
    for needle in ["bearing angle Θ, °", "axial position z, mm", "p, MPa", "injection orifice", "synthetic field"] {
        assert!(svg.contains(needle), "SVG lacks {needle:?}");
    }
    // Wrong shape: a clear error, no file.
    let e = render_pressure_field(&t, &z, &p[1..], &orifices, "bad", &d.join("bad.png"), 600, 400).unwrap_err().to_string();
    assert!(e.contains("expected n_theta·n_z = 91·21"), "{e}");
    assert!(!d.join("bad.png").exists());
}

#[test]
fn pressure_kind_reads_fields_parquet_and_orifices_from_the_study() {
    let (t, z, p) = synthetic_field(40, 9);
    let d = tmp("fields");
    for f in ["summary.parquet", "timeseries.parquet"] {
        std::fs::copy(results().join(f), d.join(f)).unwrap();
    }
    let mut rows = vec![];
    for crank in [360.0, 370.0] {
        for k in 0..z.len() {
            for j in 0..t.len() {
                let mut r = Row::new();
                r.set("candidate_id", 1usize).set("crank_deg", crank).set("theta_deg", t[j]).set("z_mm", z[k]).set("p_mpa", p[k * t.len() + j] * crank / 360.0);
                rows.push(r);
            }
        }
    }
    write_parquet(&d.join("fields.parquet"), &mut to_frame(&rows).unwrap(), &[]).unwrap();
    let f = d.join("p.svg");
    ok(&oilfilm(&["plot", d.to_str().unwrap(), "--kind", "pressure", "--candidate", "1", "--crank-deg", "369", "-o", f.to_str().unwrap()]));
    let svg = std::fs::read_to_string(&f).unwrap();
    assert!(svg.contains("mini 3000 rpm at θc = 370.0°"), "title names candidate and crank angle");
    let f = d.join("p.png");
    ok(&oilfilm(&["plot", d.to_str().unwrap(), "--kind", "pressure", "--candidate", "1", "-o", f.to_str().unwrap(), "--width", "800", "--height", "500"]));
    assert_png(&f, 800, 500);
    // No field for candidate 0.
    fails_with(&oilfilm(&["plot", d.to_str().unwrap(), "--kind", "pressure", "--candidate", "0", "-o", f.to_str().unwrap()]), &["candidate 0", "no pressure field"]);
}

/// A synthetic results directory with the columns later issues add: injector signals,
/// injection power, layouts and power savings.
fn synthetic_sweep_dir() -> PathBuf {
    let d = tmp("sweep-dir");
    let mut summary = vec![];
    let mut ts = vec![];
    for id in 0..12usize {
        let layout = if id == 0 {
            "conventional"
        } else if id % 2 == 0 {
            "row_a"
        } else {
            "row_b"
        };
        let angle = 30.0 * id as f64;
        let saving = if id == 0 { 0.0 } else { 40.0 * (angle.to_radians() * 0.5).sin() + id as f64 };
        let h = 3.0 + 0.25 * id as f64 - 0.01 * saving;
        let mut r = Row::new();
        r.set("candidate_id", id).set("label", format!("cand {id}")).set("speed_rpm", 3000.0).set("status", "ok").set("error", "");
        r.set("h_min_um", h).set("h_min_crank_deg", 650.0).set("p_max_mpa", 50.0).set("p_max_crank_deg", 370.0).set("friction_power_w", 170.0 - saving);
        r.set("layout", layout).set("rule", if id == 0 { "none" } else { "rule_3" }).set("orifice_angle_deg", angle).set("power_saving_w", saving).set("power_saving_pct", saving / 1.7);
        summary.push(r);
        for s in 0..360 {
            let c = 2.0 * s as f64;
            let t = c.to_radians();
            let mut r = Row::new();
            r.set("candidate_id", id).set("crank_deg", c).set("x_um", 20.0 * t.cos()).set("y_um", 15.0 * (t * 0.5).sin()).set("eccentricity_ratio", 0.5).set("attitude_deg", 0.0);
            r.set("h_min_um", 15.0).set("p_max_mpa", 10.0 + 5.0 * t.sin()).set("film_force_x_n", 1000.0 * t.cos()).set("film_force_y_n", 500.0 * t.sin()).set("film_force_n", 1000.0);
            r.set("friction_power_w", 150.0 + 10.0 * t.sin()).set("cylinder_pressure_mpa", 1.0).set("injection_power_w", 5.0 + t.cos());
            r.set("needle_lift_um", (50.0 * t.sin()).max(0.0)).set("piezo_disp_um", (20.0 * t.sin()).max(0.0));
            r.set("p_inj_mpa_0", 8.0 + t.sin()).set("p_inj_mpa_1", 6.0 + t.cos()).set("q_inj_lpm_0", 0.1).set("q_inj_lpm_1", 0.05);
            ts.push(r);
        }
    }
    write_parquet(&d.join("summary.parquet"), &mut to_frame(&summary).unwrap(), &[]).unwrap();
    write_parquet(&d.join("timeseries.parquet"), &mut to_frame(&ts).unwrap(), &[]).unwrap();
    d
}

#[test]
fn later_columns_injector_power_sweep_and_report() {
    let d = synthetic_sweep_dir();
    let out = tmp("sweep-out");
    for (kind, extra) in [("injector", vec!["--candidate", "3", "4"]), ("power", vec!["--candidate", "3"]), ("sweep", vec!["--x", "orifice_angle_deg"])] {
        let f = out.join(format!("{kind}.svg"));
        let mut args = vec!["plot", d.to_str().unwrap(), "--kind", kind, "-o", f.to_str().unwrap()];
        args.extend(extra);
        ok(&oilfilm(&args));
        let svg = std::fs::read_to_string(&f).unwrap();
        let want: &[&str] = match kind {
            "injector" => &["needle lift x_iv, µm", "piezo stroke x_pz, µm", "injection pressure P_inj, MPa", "injection flow Q_inj, l/min", "cand 3, row 1"],
            "power" => &["friction power, W", "injection power, W"],
            _ => &["orifice angle, °", "power saving, W", "lowest h_min over the cycle, µm", "Pareto front", "row_a", "conventional"],
        };
        for w in want {
            assert!(svg.contains(w), "{kind}: SVG lacks {w:?}");
        }
    }
    let f = out.join("sweep.png");
    ok(&oilfilm(&["plot", d.to_str().unwrap(), "--kind", "sweep", "--x", "orifice_angle_deg", "-o", f.to_str().unwrap()]));
    assert_png(&f, 1200, 800);
    fails_with(&oilfilm(&["plot", d.to_str().unwrap(), "--kind", "sweep", "-o", f.to_str().unwrap()]), &["needs --x", "orifice_angle_deg"]);
    fails_with(&oilfilm(&["plot", d.to_str().unwrap(), "--kind", "sweep", "--x", "layout", "-o", f.to_str().unwrap()]), &["not numeric"]);
    fails_with(&oilfilm(&["plot", d.to_str().unwrap(), "--kind", "sweep", "--x", "gap", "-o", f.to_str().unwrap()]), &["needs column(s) gap"]);

    // Report: ranked by power saving, the best three plus the conventional baseline.
    let rep = tmp("sweep-report");
    ok(&oilfilm(&["report", d.to_str().unwrap(), "-o", rep.to_str().unwrap(), "--top", "5"]));
    let html = std::fs::read_to_string(rep.join("index.html")).unwrap();
    assert!(html.contains("Ranked by power saving"), "{html}");
    assert_eq!(html.matches("<tr").count(), 1 + 5, "header + 5 rows");
    assert!(html.contains("including the conventional baseline") && html.contains("#0 cand 0"), "{html}");
    for k in ["orbit", "hmin", "pmax", "forces", "power", "injector", "sweep"] {
        assert!(html.contains(&format!("<img src=\"{k}.png\"")), "report lacks {k}");
        assert_eq!(png_size(&rep.join(format!("{k}.png"))), (1200, 800));
    }
}

#[test]
fn report_of_a_run_ranks_by_h_min_and_embeds_standard_plots() {
    let rep = tmp("report");
    let o = oilfilm(&["report", results().to_str().unwrap(), "-o", rep.to_str().unwrap()]);
    ok(&o);
    let html = std::fs::read_to_string(rep.join("index.html")).unwrap();
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert!(html.contains("Ranked by lowest film thickness"), "{html}");
    assert!(html.contains("mini 2400 rpm") && html.contains("mini 3000 rpm"));
    for k in ["orbit", "hmin", "pmax", "forces", "power"] {
        assert!(html.contains(&format!("<img src=\"{k}.png\"")), "report lacks {k}");
        assert_png(&rep.join(format!("{k}.png")), 1200, 800);
    }
    assert!(!html.contains("injector.png") && !html.contains("sweep.png"));
}

#[test]
fn sweep_renderer_from_a_data_frame() {
    let mut rows = vec![];
    for i in 0..20usize {
        let mut r = Row::new();
        let x = i as f64;
        r.set("candidate_id", i)
            .set("label", format!("c{i}"))
            .set("status", "ok")
            .set("h_min_um", 2.0 + (x * 0.7).sin() + 0.1 * x)
            .set("power_saving_w", 30.0 * (x * 0.3).cos().abs())
            .set("injection_pressure_mpa", 2.0 + x);
        rows.push(r);
    }
    let df = to_frame(&rows).unwrap();
    let f = tmp("sweep-df").join("s.png");
    render_sweep(&df, "injection_pressure_mpa", "synthetic sweep", &f, 1000, 500).unwrap();
    assert_png(&f, 1000, 500);
    let e = render_sweep(&df, "nope", "x", &f, 1000, 500).unwrap_err().to_string();
    assert!(e.contains("nope") && e.contains("injection_pressure_mpa"), "{e}");
}

// ---------------------------------------------------------------------------------------
// A real coupled-injector run: the bundled ice_injector study, reduced.

/// `studies/ice_injector.toml` cut down to seconds: layout f only (two orifice rows, so
/// per-row series), a 40×9 grid (36×9 stalls the corrector of the piezo case), 360 steps per cycle, a looser periodicity test, and the
/// film field saved at θc = 370° (just after firing) for the pressure map. Every
/// replacement must match, so a change of the bundled study breaks this loudly.
fn reduced_ice_injector() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/studies/ice_injector.toml");
    let mut text = std::fs::read_to_string(path).unwrap();
    for (from, to) in [("grid = \"90x21\"", "grid = \"40x9\""), ("steps_per_cycle = 720", "steps_per_cycle = 360\nperiodic_tol = 0.01"), ("  { name = \"a\", angles_deg = [180] },\n", "")] {
        assert!(text.contains(from), "studies/ice_injector.toml no longer contains {from:?}");
        text = text.replacen(from, to, 1);
    }
    text + "\n[output]\npressure_fields_deg = [370.0]\n"
}

/// The reduced study and its results directory, run once (library API) for all tests.
fn injector_run() -> &'static (oilfilm::run::Plan, PathBuf) {
    static RUN: OnceLock<(oilfilm::run::Plan, PathBuf)> = OnceLock::new();
    RUN.get_or_init(|| {
        let study = oilfilm::run::Plan::from_str_named(&reduced_ice_injector(), "ice_injector_reduced.toml").unwrap();
        let t0 = std::time::Instant::now();
        let outcomes = oilfilm::run::run_all(&study);
        println!("reduced ice_injector: {} candidates in {:.1} s", outcomes.len(), t0.elapsed().as_secs_f64());
        for o in &outcomes {
            assert!(o.result.is_ok(), "{}: {:?}", o.case.label, o.result.as_ref().err());
        }
        let out = tmp("injector-run");
        oilfilm::run::write_results(&study, &outcomes, &out).unwrap();
        (study, out)
    })
}

fn request(kind: PlotKind, candidates: &[i64], out: PathBuf, w: u32, h: u32) -> PlotRequest {
    let mut r = PlotRequest::new(kind);
    r.candidates = candidates.to_vec();
    r.out = Some(out);
    r.width = w;
    r.height = h;
    r
}

/// Candidate ids of the reduced run: conventional, f prescribed, f with the piezo injector.
fn ids_by_injection(study: &oilfilm::run::Plan) -> (i64, i64, i64) {
    let d = study.designs();
    let find = |layout: &str, inj: &str| d.iter().position(|d| d.layout == layout && d.injection == inj).unwrap_or_else(|| panic!("no design {layout}/{inj}")) as i64;
    (find("conventional", "none"), find("f", "prescribed"), find("f", "piezo"))
}

#[test]
fn injector_plot_of_a_real_coupled_run_has_one_series_per_row() {
    let (study, dir) = injector_run();
    let (conv, presc, piezo) = ids_by_injection(study);
    // The run wrote real, non-trivial injector signals for both rows of the piezo case.
    let ts = oilfilm::results::read_parquet(&dir.join("timeseries.parquet")).unwrap();
    for c in ["needle_lift_um_0", "needle_lift_um_1", "piezo_disp_um_0", "piezo_disp_um_1", "p_inj_mpa_0", "p_inj_mpa_1", "q_inj_lpm_1"] {
        let col = ts.column(c).unwrap_or_else(|_| panic!("timeseries lacks {c}")).f64().unwrap().clone();
        assert!(col.iter().flatten().any(|v| v > 0.0), "{c} is never positive");
    }
    let out = tmp("injector-real");
    // PNG of the requested size, default selection (the injector candidates).
    let f = plot(dir, &request(PlotKind::Injector, &[], out.join("inj.png"), 900, 1000)).unwrap();
    assert_png(&f, 900, 1000);
    // One candidate, two rows: a series per row, named with the row's bearing angle, on
    // axes that carry their units.
    let f = plot(dir, &request(PlotKind::Injector, &[piezo], out.join("inj.svg"), 900, 1000)).unwrap();
    let svg = std::fs::read_to_string(&f).unwrap();
    for t in
        ["orifice row 0 (Θ = 180°)", "orifice row 1 (Θ = 225°)", "needle lift x_iv, µm", "piezo stroke x_pz, µm", "injection pressure P_inj, MPa", "injection flow Q_inj, l/min", "crank angle θc, °"]
    {
        assert!(svg.contains(t), "injector SVG lacks {t:?}");
    }
    // The needle lift reaches its 300 µm stop in this run: the needle panel's ticks span it.
    assert!(svg.lines().any(|l| l.trim() == "300"), "needle-lift axis does not reach the real 300 µm lift");
    // Beside the prescribed case: its rule's P_inj is overlaid, the injector panels only
    // show the coupled case.
    let f = plot(dir, &request(PlotKind::Injector, &[presc, piezo], out.join("both.svg"), 900, 1000)).unwrap();
    let svg = std::fs::read_to_string(&f).unwrap();
    let label = |id: i64| oilfilm::run::cases(study)[id as usize].label.clone();
    assert!(svg.contains(&format!("{}, row 1 (Θ = 225°)", label(presc))) && svg.contains(&format!("{}, row 1 (Θ = 225°)", label(piezo))), "both candidates' rows in the legend");
    // A candidate without injector signals: a clear error naming the ones that have them.
    for id in [conv, presc] {
        let e = plot(dir, &request(PlotKind::Injector, &[id], out.join("x.png"), 600, 400)).unwrap_err();
        assert!(matches!(e, PlotError::NoInjectorSignals { .. }), "{e}");
        let m = e.to_string();
        assert!(m.contains("ran without an injector model") && m.contains(&format!("{piezo} ({})", label(piezo))), "{m}");
    }
    // The report adds the injector plot.
    let rep = tmp("injector-report");
    ok(&oilfilm(&["report", dir.to_str().unwrap(), "-o", rep.to_str().unwrap()]));
    let html = std::fs::read_to_string(rep.join("index.html")).unwrap();
    assert!(html.contains("<img src=\"injector.png\""), "{html}");
    assert_png(&rep.join("injector.png"), 1200, 800);
}

#[test]
fn hybrid_orifice_marks_follow_the_designs_bearing() {
    let (study, dir) = injector_run();
    for (id, d) in study.designs().iter().enumerate() {
        let want: Vec<OrificeMark> = study.hybrid_bearing(d).orifices.iter().map(|o| OrificeMark { theta_deg: o.angle_deg, z_mm: o.z_m * 1e3, diameter_mm: o.diameter_m * 1e3 }).collect();
        let got = candidate_orifices(dir, id as i64).unwrap();
        assert_eq!(got.len(), want.len(), "candidate {id} ({})", d.layout);
        for (g, w) in got.iter().zip(&want) {
            assert!((g.theta_deg - w.theta_deg).abs() < 1e-9 && (g.z_mm - w.z_mm).abs() < 1e-9 && (g.diameter_mm - w.diameter_mm).abs() < 1e-9, "candidate {id}: {g:?} vs {w:?}");
        }
    }
    // Layout f: rows at 180° and 225°, each a pair at z = 0.2·45 = 9 mm and 0.8·45 = 36 mm.
    let (conv, _, piezo) = ids_by_injection(study);
    assert!(candidate_orifices(dir, conv).unwrap().is_empty());
    let f = candidate_orifices(dir, piezo).unwrap();
    let expect = [(180.0, 9.0), (180.0, 36.0), (225.0, 9.0), (225.0, 36.0)];
    assert_eq!(f.len(), 4);
    for (m, (t, z)) in f.iter().zip(expect) {
        assert!((m.theta_deg - t).abs() < 1e-9 && (m.z_mm - z).abs() < 1e-9 && (m.diameter_mm - 3.0).abs() < 1e-9, "{m:?}");
    }
    assert_eq!(hybrid_orifice_marks(&[90.0], 0.25, 2.0, 40.0), vec![OrificeMark { theta_deg: 90.0, z_mm: 10.0, diameter_mm: 2.0 }, OrificeMark { theta_deg: 90.0, z_mm: 30.0, diameter_mm: 2.0 }]);
    assert!(matches!(candidate_orifices(dir, 99), Err(PlotError::UnknownCandidate { id: 99, .. })));
}

#[test]
fn pressure_map_of_a_hybrid_candidate_draws_its_orifices() {
    let (study, dir) = injector_run();
    let (conv, presc, _) = ids_by_injection(study);
    let out = tmp("hybrid-pressure");
    let f = plot(dir, &request(PlotKind::Pressure, &[presc], out.join("p.png"), 1000, 600)).unwrap();
    assert_png(&f, 1000, 600);
    let svg_of = |id: i64, name: &str| {
        let f = plot(dir, &request(PlotKind::Pressure, &[id], out.join(name), 1000, 600)).unwrap();
        std::fs::read_to_string(f).unwrap()
    };
    let svg = svg_of(presc, "p.svg");
    assert!(svg.contains("injection orifice") && svg.contains("θc = 370.0°"), "hybrid map lacks its orifices");
    // Each orifice is a white ring inside a black one, plus the legend's ring: layout f's
    // two rows × two orifices give 2·4 + 1 circles.
    assert_eq!(svg.matches("<circle").count(), 2 * 4 + 1, "orifice rings on the hybrid map");
    let svg = svg_of(conv, "c.svg");
    assert!(!svg.contains("injection orifice") && !svg.contains("<circle"), "the conventional bearing has no orifices");
}

// ---------------------------------------------------------------------------------------
// Sweep labels on a large front.

#[test]
fn greedy_label_placement_never_overlaps_on_a_200_point_front() {
    // A 200-point front in pixels: a descending quarter circle over a 1000×700 plot.
    let area = LabelBox { x: 100, y: 50, w: 1000, h: 700 };
    let anchors: Vec<(i32, i32)> = (0..200)
        .map(|i| {
            let t = std::f64::consts::FRAC_PI_2 * i as f64 / 199.0;
            (100 + (950.0 * t.sin()) as i32, 750 - (650.0 * t.cos()) as i32)
        })
        .collect();
    let sizes: Vec<(i32, i32)> = (0..200).map(|i| (60 + 7 * (i % 9), 15)).collect();
    let markers: Vec<LabelBox> = anchors.iter().map(|&(x, y)| LabelBox { x: x - 4, y: y - 4, w: 9, h: 9 }).collect();
    for max in [10, 1000] {
        let boxes = place_labels(&anchors, &sizes, 6, area, &markers, max);
        assert_eq!(boxes.len(), 200);
        let placed: Vec<(usize, LabelBox)> = boxes.iter().enumerate().filter_map(|(i, b)| b.map(|b| (i, b))).collect();
        assert!(boxes[0].is_some(), "the first (best) label is always placed when it fits");
        assert!(placed.len() >= 8 && placed.len() <= max.min(199), "placed {} of 200 (max {max})", placed.len());
        for (k, &(i, a)) in placed.iter().enumerate() {
            assert!(a.inside(&area), "label {i} leaves the plot: {a:?}");
            assert_eq!((a.w, a.h), sizes[i]);
            assert!(markers.iter().all(|m| !m.intersects(&a)), "label {i} covers a marker");
            // Beside its own anchor: within a gap + box of the point.
            let (ax, ay) = anchors[i];
            assert!(ax >= a.x - 6 - a.w && ax <= a.x + a.w + 6 && ay >= a.y - 6 - a.h && ay <= a.y + a.h + 6, "label {i} is far from its point");
            for &(j, b) in &placed[k + 1..] {
                assert!(!a.intersects(&b), "labels {i} {a:?} and {j} {b:?} overlap");
            }
        }
    }
    // Two labels of one spot: the second goes elsewhere or is dropped, never on top.
    let b = place_labels(&[(500, 400), (500, 400), (500, 400)], &[(80, 15); 3], 5, area, &[], 10);
    assert!(b.iter().all(|x| x.is_some()) && !b[0].unwrap().intersects(&b[1].unwrap()) && !b[1].unwrap().intersects(&b[2].unwrap()));
}

#[test]
fn sweep_of_a_200_point_front_renders_with_few_separate_labels() {
    let mut rows = vec![];
    for i in 0..200usize {
        // All on the front: saving falls as h_min rises.
        let t = std::f64::consts::FRAC_PI_2 * i as f64 / 199.0;
        let mut r = Row::new();
        r.set("candidate_id", i).set("label", format!("design {i}")).set("status", "ok").set("layout", if i % 2 == 0 { "a" } else { "f" });
        r.set("h_min_um", 2.0 + 6.0 * t.sin()).set("power_saving_w", 40.0 * t.cos()).set("p_inj_high_mpa", 6.0 + (i % 4) as f64 * 2.0);
        rows.push(r);
    }
    let df = to_frame(&rows).unwrap();
    let d = tmp("sweep-200");
    let f = d.join("s.png");
    render_sweep(&df, "p_inj_high_mpa", "200-point front", &f, 1200, 800).unwrap();
    assert_png(&f, 1200, 800);
    let f = d.join("s.svg");
    render_sweep(&df, "p_inj_high_mpa", "200-point front", &f, 1200, 800).unwrap();
    let svg = std::fs::read_to_string(&f).unwrap();
    // plotters writes each text's content on a line of its own.
    let texts: Vec<&str> = svg.lines().map(str::trim).collect();
    let n = (0..200).filter(|i| texts.contains(&format!("#{i} design {i}").as_str())).count();
    assert!((3..=10).contains(&n), "{n} front labels drawn (want 3..=10)");
    assert!(texts.contains(&"#0 design 0"), "the largest saving is labelled");
    assert!(texts.contains(&"#199 design 199"), "the thickest film is labelled");
}

// ---------------------------------------------------------------------------------------
// Sweep figure: legends off the data, a robust power-saving axis, zero printed as 0.

/// Savings of a 129-candidate engine-like sweep: the conventional bearing at 0 W, the bulk
/// spread over −900..0 W, and one candidate 3.9 kW worse than the rest (the shape of
/// `ice_hybrid_rules`).
fn outlier_savings() -> Vec<f64> {
    (0..129usize)
        .map(|i| match i {
            0 => 0.0,
            87 => -3897.0,
            _ => -900.0 * ((i * 37 % 128) as f64 / 127.0).powi(2),
        })
        .collect()
}

/// A summary (and small time series) of that sweep: layouts a–h plus the conventional
/// bearing, whose injection power is −0 W, as the runner writes it.
fn outlier_sweep_dir() -> PathBuf {
    let d = tmp("outlier-sweep");
    let savings = outlier_savings();
    let mut summary = vec![];
    let mut ts = vec![];
    for (id, &saving) in savings.iter().enumerate() {
        let layout = if id == 0 { "conventional".to_string() } else { ((b'a' + ((id - 1) % 8) as u8) as char).to_string() };
        let p_high = if id == 0 { 0.0 } else { 6.0 + 2.0 * ((id - 1) / 8 % 4) as f64 };
        let mut r = Row::new();
        r.set("candidate_id", id).set("label", format!("{layout} {p_high} MPa")).set("speed_rpm", 3000.0).set("status", "ok").set("error", "");
        r.set("h_min_um", 5.0 + 4.0 * ((id * 53 % 129) as f64 / 128.0)).set("p_max_mpa", 50.0).set("friction_power_w", 170.0 - saving);
        r.set("injection_power_w", if id == 0 { -0.0 } else { 10.0 * p_high }).set("layout", layout.as_str()).set("p_inj_high_mpa", p_high);
        r.set("power_saving_w", saving).set("power_saving_pct", saving / 1.7);
        summary.push(r);
        for s in 0..36 {
            let c = 20.0 * s as f64;
            let t = c.to_radians();
            let mut r = Row::new();
            r.set("candidate_id", id).set("crank_deg", c).set("x_um", 20.0 * t.cos()).set("y_um", 15.0 * t.sin()).set("eccentricity_ratio", 0.5).set("h_min_um", 15.0).set("p_max_mpa", 10.0);
            r.set("film_force_x_n", 1000.0 * t.cos()).set("film_force_y_n", 500.0 * t.sin()).set("film_force_n", 1000.0).set("friction_power_w", 150.0);
            ts.push(r);
        }
    }
    write_parquet(&d.join("summary.parquet"), &mut to_frame(&summary).unwrap(), &[]).unwrap();
    write_parquet(&d.join("timeseries.parquet"), &mut to_frame(&ts).unwrap(), &[]).unwrap();
    d
}

#[test]
fn robust_axis_range_leaves_out_a_far_outlier_and_counts_it() {
    let v = outlier_savings();
    let bulk_min = v.iter().copied().filter(|&s| s > -1000.0).fold(f64::INFINITY, f64::min);
    // The plain padded range reaches the outlier; the robust one stops just past the bulk.
    let r = robust_range(&v, true);
    assert!(r.lo <= bulk_min && r.lo > bulk_min - 0.1 * bulk_min.abs(), "axis {:?} vs bulk down to {bulk_min}", (r.lo, r.hi));
    assert!(r.hi >= 0.0 && r.hi < 100.0, "{r:?}");
    assert_eq!((r.below, r.above, r.clamped()), (1, 0, 1));
    assert_eq!(r.clamp(-3897.0), r.lo);
    // Either end, and values that are no outliers stay in range.
    let up: Vec<f64> = v.iter().map(|s| -s).collect();
    let r = robust_range(&up, true);
    assert_eq!((r.below, r.above), (0, 1));
    let smooth: Vec<f64> = (0..50).map(|i| (i as f64 * 0.3).sin() * 40.0).collect();
    assert_eq!(robust_range(&smooth, true).clamped(), 0);
    // A tail that thins out beyond the quartile fences (the sweep's −712…−898 W) stays on
    // the axis; only the point past a gap wider than one IQR is clamped.
    let mut tail: Vec<f64> = (0..120).map(|i| -200.0 * i as f64 / 119.0).collect();
    tail.extend([-500.0, -560.0, -640.0, -700.0, -3879.0]);
    let r = robust_range(&tail, true);
    assert!(r.lo <= -700.0 && r.lo > -800.0, "{r:?}");
    assert_eq!(r.clamped(), 1);
}

/// Whether any box of `a` intersects any of `b`.
fn any_overlap(a: &[oilfilm::plot::LabelBox], b: &[oilfilm::plot::LabelBox]) -> bool {
    a.iter().any(|x| b.iter().any(|y| x.intersects(y)))
}

#[test]
fn sweep_legends_stay_off_the_data_and_outliers_sit_on_the_axis_edge() {
    let d = outlier_sweep_dir();
    let df = oilfilm::results::read_parquet(&d.join("summary.parquet")).unwrap();
    for (w, h) in [(1200, 800), (800, 500), (2400, 1600)] {
        let l: SweepLayout = sweep_layout(&df, "p_inj_high_mpa", "outlier sweep", w, h).unwrap();
        assert_eq!(l.plots.len(), 2);
        // Nine legend entries (conventional, a–h) on the left, two on the right: all in the
        // band above the plots, clear of every marker.
        assert_eq!(l.legend.len(), 9 + 2, "{w}x{h}");
        assert!(!any_overlap(&l.legend, &l.plots), "{w}x{h}: a legend entry lies inside a plotting area");
        assert!(!any_overlap(&l.legend, &l.markers), "{w}x{h}: a legend entry covers a data point");
        assert!(!any_overlap(&l.legend, &l.labels), "{w}x{h}: a legend entry covers a label");
        // Labels: none on a marker, none on another label.
        assert!(!l.labels.is_empty());
        assert!(!any_overlap(&l.labels, &l.markers), "{w}x{h}: a label covers a data point");
        for (i, a) in l.labels.iter().enumerate() {
            assert!(l.labels[i + 1..].iter().all(|b| !a.intersects(b)), "{w}x{h}: labels overlap");
        }
        // Every candidate has a marker in each panel (129 + 129 + the front's).
        assert!(l.markers.len() > 2 * 129, "{}", l.markers.len());
        // The axis stops at the bulk; the outlier is counted and named in the caption.
        assert!(l.saving_range_w.0 > -1000.0 && l.saving_range_w.0 < -900.0, "{:?}", l.saving_range_w);
        assert_eq!(l.clamped, 1);
        let c = l.caption.as_deref().unwrap();
        assert!(c.starts_with("1 point beyond the power-saving axis drawn at its edge (▼)") && c.contains("#87 ") && c.contains("-3897 W"), "{c}");
    }
    // The drawn figure says so and draws the outlier as a triangle in both panels.
    let f = tmp("outlier-sweep-out").join("s.svg");
    ok(&oilfilm(&["plot", d.to_str().unwrap(), "--kind", "sweep", "--x", "p_inj_high_mpa", "-o", f.to_str().unwrap()]));
    let svg = std::fs::read_to_string(&f).unwrap();
    assert!(svg.contains("1 point beyond the power-saving axis drawn at its edge (▼)"), "caption missing");
    assert_eq!(svg.matches("<polygon").count(), 2, "one edge triangle per panel");
    for t in ["conventional", "candidate", "Pareto front"] {
        assert!(svg.lines().any(|l| l.trim() == t), "legend lacks {t:?}");
    }
    // Without outliers: no caption, no triangles.
    let mut rows = vec![];
    for i in 0..20usize {
        let mut r = Row::new();
        r.set("candidate_id", i)
            .set("label", format!("c{i}"))
            .set("status", "ok")
            .set("h_min_um", 2.0 + 0.1 * i as f64)
            .set("power_saving_w", 30.0 * (i as f64 * 0.3).cos().abs())
            .set("p_mpa", i as f64);
        rows.push(r);
    }
    let l = sweep_layout(&to_frame(&rows).unwrap(), "p_mpa", "smooth", 1200, 800).unwrap();
    assert_eq!((l.clamped, l.caption.as_deref()), (0, None));
    assert_eq!(l.legend.len(), 2, "no layouts: only the right panel's legend");
}

#[test]
fn report_prints_zero_for_negative_zero_and_round_off() {
    for v in [0.0, -0.0, -1e-9, 1e-9, -4e-7] {
        assert_eq!(format_number(v), "0", "{v:e}");
    }
    assert_eq!(format_number(-0.25), "-0.250");
    assert_eq!(format_number(-3897.0), "-3897");
    assert_eq!(format_number(2.5e-3), "2.500e-3");
    let d = outlier_sweep_dir();
    let rep = tmp("outlier-report");
    ok(&oilfilm(&["report", d.to_str().unwrap(), "-o", rep.to_str().unwrap(), "--top", "200"]));
    let html = std::fs::read_to_string(rep.join("index.html")).unwrap();
    assert!(!html.contains("-0.000"), "negative zero printed as -0.000");
    // The conventional bearing's row: its injection power (−0 W) and power saving print as 0.
    let cells = |line: &str, tag: &str| -> Vec<String> { line.split(&format!("</{tag}>")).filter_map(|c| c.rsplit('>').next()).map(str::to_string).collect() };
    let header = cells(html.lines().find(|l| l.starts_with("<tr><th>")).expect("table header"), "th");
    let row = cells(html.lines().find(|l| l.contains("<td class=\"l\">conventional</td>")).expect("conventional row"), "td");
    let at = |col: &str| row[header.iter().position(|h| h == col).unwrap_or_else(|| panic!("no column {col}"))].clone();
    assert_eq!((at("injection_power_w"), at("power_saving_w"), at("power_saving_pct")), ("0".into(), "0".into(), "0".into()), "{row:?}");
    assert_eq!(at("h_min_um"), format_number(5.0));
    assert!(html.contains("<img src=\"sweep.png\""));
}
