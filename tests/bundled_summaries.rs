//! Regression: every bundled study, reduced to a coarse grid and few steps so CI can afford
//! it, gives summaries bit-identical to the stored hashes (`tests/data/bundled_summary_hashes.txt`,
//! written by the commit before the run-layer refactor of issue #12 with
//! `OILFILM_WRITE_HASHES=1`). A refactor that changes any number, label, status or error
//! text of any candidate changes a hash.
//!
//! Re-pinned once on purpose (issue #13, the coupled pocket iteration and the SOR's rounding
//! floor at feed holes): the conventional studies' hashes are unchanged; in the hybrid ones
//! every candidate that ran before agrees within 5e-6 relative (h_min, p_max, friction,
//! flow, pump power; most to 1e-13), spurious failures became ok (reduced `ice_hybrid_rules`
//! 110 → 127 of 129, the other two a period-2 orbit; `ice_injector` 4 → 5 of 5), the top 10
//! is the same, and `ice_design_space` gained its capillaries.
//!
//! Re-pinned again on purpose (issue #15: a step takes its rule's value just before the
//! step's end, so a crank window is no longer one step too long). The conventional studies
//! and `hrc_flexible` are unchanged; in the four hybrid ones every candidate keeps its
//! status and each study's top 10, and at these reduced studies' 5× longer steps the
//! one-step window moved the injected flow by up to 9.4 % (`ice_hybrid_rules`), h_min by up
//! to 2.2 % and p_max by up to 2.4 %.
//!
//! Re-pinned a third time on purpose (issue #15: `steps = "adaptive"` and `jacobian =
//! "broyden"` became the defaults; a rule's jumps enter the cycle means at their right
//! limits, a step starting at one is backward Euler, and R4's attitude window is its mean
//! over the step's arc). Against the previous pins: the conventional studies move by ≤ 2.6e-3
//! (p_max; the new defaults alone), `hrc_hybrid` and `ice_injector` by ≤ 0.8 %; in the reduced
//! `ice_hybrid_rules` (5° steps) two candidates that failed now converge (16, 126) and none
//! fails that did not, and R4 candidates move by up to 78 % in injected flow; the reduced
//! `ice_hybrid_rules` and design-space shard rank the same ten candidates with neighbours
//! swapped (29/45; 300 from 3rd to 6th), and the 10th of `ice_hybrid_rules` changes (31 → 13).
//! At full size `ice_hybrid_rules` ranks the same top 10 (README).
//!
//! Re-pinned a fourth time on purpose (issue #15: an injector model runs the adaptive steps
//! too, its state rewound for rejected steps). Only `ice_injector` changed, and only its two
//! piezo candidates: at these 5° output steps they move by ≤ 0.56 % (p_max) and ≤ 0.50 %
//! (injected flow), keep their status and the ranking, and take 2 943 and 4 235 film solves
//! instead of 4 339 and 6 780.
//!
//! Re-pinned a fifth time on purpose (session 13, issue #15: on an SOR or GPU film a shut
//! check valve or blind pocket closes once its continuity is within 100 × the solver's
//! residual of its flow scale, `SupplyFilm::with_shut_tolerance`, and a slot keeps the film
//! response K of its last four unknown sets instead of one). `ice_chl`, `hrc_chl`,
//! `hrc_flexible` and the design-space shard (capillaries, which keep the tight tolerance)
//! are unchanged; `hrc_hybrid`, `ice_hybrid_rules` and `ice_injector` keep every status and
//! their top 10, and move by ≤ 3.1e-6 (h_min), 4.9e-5 (p_max), 8.8e-6 (friction) and 4.9e-6
//! (injected flow), with 9 % fewer film solves on `ice_hybrid_rules` (368 474 → 335 129).
//!
//! Re-pinned a sixth time on purpose (session 14, issue #15: the SOR's axial-mode correction,
//! `[film.solver_params] axial_correction`, became `"auto"`, on for films without orifices).
//! Every study has such films (the conventional studies, `hrc_flexible`, and the hybrid
//! studies' conventional baselines), so every hash moved; the hybrid candidates' own films
//! are untouched. Every status and every top 10 is the same; against the previous pins the
//! conventional candidates move by ≤ 2.5e-4 (h_min, `hrc_flexible`), 4.4e-4 (p_max,
//! `hrc_flexible`; `ice_chl` 1.9e-4) and 1.1e-5 (friction); in the hybrid studies only the
//! baseline moves (≤ 5.1e-7 h_min, 3.7e-5 p_max, `hrc_hybrid`), and with it the other
//! candidates' power-relative columns.
//!
//! Re-pinned a seventh time on purpose (session 15, issue #15: `[integration] periodic_test =
//! "end_state"` became the default: a run also ends when a cycle's end position repeats its
//! start closely enough that the next cycle would repeat it, one cycle earlier, so the
//! reported orbit is the cycle before the one reported so far). Every study has candidates
//! it ends earlier (injector and JFO candidates, and R4's attitude windows from rest, keep
//! the repeated-cycle test), so every hash moved. Reduced as here, against the previous
//! pins: every status and every top 10 is the same; the ok candidates move by ≤ 1.44e-3
//! (h_min, `ice_hybrid_rules`), 1.31e-3 (p_max; `hrc_flexible` 1.0e-3), 1.74e-4 (friction)
//! and 4.23e-4 (injected flow), within `periodic_tol`'s 10⁻³ c of orbit; film solves fall
//! 20 % on `ice_hybrid_rules` (335 131 → 266 293) and 14 % on the design-space shard.
//!
//! The hash covers every summary column but `wall_s`, rows by `candidate_id`, columns by
//! name, floats by their bits (NaN as `nan`). It is exact on one machine class: the solvers
//! are deterministic, but a CPU with other SIMD paths in a dependency could move the last
//! bit, in which case rerun the writer on the previous commit and compare again.

use polars::prelude::*;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The bundled studies, reduced: `(name, how to run it)`. The design space runs one shard of
/// 150 (≈ 15 candidates) and is merged with `--partial`.
const STUDIES: [(&str, Option<&str>); 7] =
    [("ice_chl", None), ("hrc_chl", None), ("hrc_hybrid", None), ("hrc_flexible", None), ("ice_hybrid_rules", None), ("ice_injector", None), ("ice_design_space", Some("0/150"))];

/// The study's text on a 36×9 grid with a fifth of the steps.
fn reduced(name: &str) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join(format!("studies/{name}.toml"))).unwrap();
    let mut out = String::new();
    for l in text.lines() {
        let t = l.trim_start();
        let line = if t.starts_with("grid =") {
            "grid = \"36x9\"".to_string()
        } else if let Some(v) = t.strip_prefix("steps_per_cycle =") {
            let n: usize = v.split('#').next().unwrap().trim().parse().unwrap();
            format!("steps_per_cycle = {}", (n / 5).max(72))
        } else {
            l.to_string()
        };
        out.push_str(&line);
        out.push('\n');
    }
    out
}

/// The binary under test: this build's, or `OILFILM_BIN` (another commit's, to write or
/// compare hashes against).
fn oilfilm(args: &[&str]) {
    let bin = std::env::var("OILFILM_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_oilfilm").to_string());
    let o = Command::new(bin).args(args).output().unwrap();
    assert!(o.status.success(), "oilfilm {}: {}", args.join(" "), String::from_utf8_lossy(&o.stderr));
}

/// FNV-1a of the summary's canonical text.
fn summary_hash(path: &Path) -> String {
    let df = ParquetReader::new(std::fs::File::open(path).unwrap()).finish().unwrap();
    let df = df.sort(["candidate_id"], SortMultipleOptions::default()).unwrap();
    let mut names: Vec<String> = df.get_column_names().iter().map(|s| s.to_string()).filter(|n| n != "wall_s").collect();
    names.sort();
    let mut text = String::new();
    for i in 0..df.height() {
        for n in &names {
            let v = df.column(n).unwrap().get(i).unwrap();
            let cell = match v {
                AnyValue::Null => "null".to_string(),
                AnyValue::Float64(x) if x.is_nan() => "nan".to_string(),
                AnyValue::Float64(x) => format!("{:016x}", x.to_bits()),
                AnyValue::Float32(x) => format!("{:08x}", x.to_bits()),
                AnyValue::String(s) => s.to_string(),
                other => other.to_string(),
            };
            text.push_str(n);
            text.push('=');
            text.push_str(&cell);
            text.push('\n');
        }
    }
    let mut h: u64 = 0xcbf29ce484222325;
    for b in text.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    format!("{h:016x} {} rows", df.height())
}

fn run_reduced(name: &str, shard: Option<&str>, dir: &Path) -> PathBuf {
    let study = dir.join(format!("{name}.toml"));
    std::fs::write(&study, reduced(name)).unwrap();
    let out = dir.join(name);
    let (s, o) = (study.to_str().unwrap(), out.to_str().unwrap());
    match shard {
        None => oilfilm(&["run", s, "--out", o]),
        Some(sh) => {
            oilfilm(&["run", s, "--out", o, "--shard", sh]);
            oilfilm(&["merge", o, "--partial"]);
        }
    }
    out.join("summary.parquet")
}

#[test]
fn bundled_study_summaries_are_bit_identical_to_the_stored_hashes() {
    let dir = std::env::temp_dir().join(format!("oilfilm-bundled-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let got: Vec<String> = STUDIES.iter().map(|(n, sh)| format!("{n} {}", summary_hash(&run_reduced(n, *sh, &dir)))).collect();
    let stored = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/bundled_summary_hashes.txt");
    if std::env::var_os("OILFILM_WRITE_HASHES").is_some() {
        std::fs::write(&stored, got.join("\n") + "\n").unwrap();
        return;
    }
    let want = std::fs::read_to_string(&stored).expect("tests/data/bundled_summary_hashes.txt");
    let want: Vec<&str> = want.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(got.len(), want.len());
    let diff: Vec<String> = got.iter().zip(&want).filter(|(g, w)| g != w).map(|(g, w)| format!("got  {g}\nwant {w}")).collect();
    assert!(diff.is_empty(), "bundled summaries changed:\n{}", diff.join("\n"));
    let _ = std::fs::remove_dir_all(&dir);
}
