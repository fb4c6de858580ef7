//! Past one machine, for real: a single-node Slurm cluster (Debian's slurmctld, slurmd,
//! munge, started by hand on loopback by deploy/slurm/ci-cluster.sh) runs a sweep as a
//! job array of three shards plus the merge job (--dependency=afterok), and the merged
//! ranking equals a local single-process run.
//!
//! Without Slurm installed the test prints SKIP and passes, unless OILFILM_REQUIRE_SLURM=1
//! (set by .ci/run, which installs the packages): then it fails.
use polars::prelude::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

mod common;

fn study_text() -> String {
    common::compressor_sweep("slurm", &[1.0, 3.0])
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn have(bin: &str) -> bool {
    Command::new("sh").args(["-c", &format!("command -v {bin}")]).output().is_ok_and(|o| o.status.success())
}

/// Stops the daemons however the test ends.
struct Cluster(PathBuf);

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new("bash").arg(root().join("deploy/slurm/ci-cluster.sh")).arg("stop").arg(&self.0).status();
    }
}

fn read(p: &Path) -> DataFrame {
    ParquetReader::new(std::fs::File::open(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).finish().unwrap()
}

fn logs(dir: &Path) -> String {
    let mut s = String::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let n = e.file_name().to_string_lossy().to_string();
        if n.ends_with(".out") || n.ends_with(".log") {
            s += &format!("--- {n}\n{}\n", std::fs::read_to_string(e.path()).unwrap_or_default());
        }
    }
    s
}

#[test]
fn slurm_job_array_sweep_merges_to_the_local_ranking() {
    let required = std::env::var("OILFILM_REQUIRE_SLURM").is_ok_and(|v| v == "1");
    let missing: Vec<&str> = ["munged", "slurmctld", "slurmd", "sbatch", "squeue", "sinfo"].into_iter().filter(|b| !have(b)).collect();
    if !missing.is_empty() {
        assert!(!required, "OILFILM_REQUIRE_SLURM=1 but {missing:?} not found (apt-get install slurmctld slurmd slurm-client munge)");
        println!("SKIP: Slurm not installed ({missing:?} missing); set OILFILM_REQUIRE_SLURM=1 to make this a failure");
        return;
    }
    let base = std::env::temp_dir().join(format!("oilfilm-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    std::fs::create_dir_all(&base).unwrap();
    let cdir = base.join("cluster");
    let up = Command::new("bash").arg(root().join("deploy/slurm/ci-cluster.sh")).arg("start").arg(&cdir).output().unwrap();
    let _guard = Cluster(cdir.clone());
    assert!(up.status.success(), "cluster did not start:\n{}{}{}", String::from_utf8_lossy(&up.stdout), String::from_utf8_lossy(&up.stderr), logs(&cdir));
    let conf = cdir.join("slurm.conf");
    let study = base.join("slurm.toml");
    std::fs::write(&study, study_text()).unwrap();
    let out = base.join("out");
    let bin = env!("CARGO_BIN_EXE_oilfilm");

    // The array and the merge job, as deploy/slurm/submit.sh submits them.
    let sub =
        Command::new("bash").arg(root().join("deploy/slurm/submit.sh")).args(["3", study.to_str().unwrap(), out.to_str().unwrap()]).env("SLURM_CONF", &conf).env("OILFILM", bin).output().unwrap();
    assert!(sub.status.success(), "sbatch failed: {}{}", String::from_utf8_lossy(&sub.stderr), logs(&cdir));
    let ids = String::from_utf8_lossy(&sub.stdout).trim().to_string();
    let (array, merge) = ids.split_once(' ').unwrap_or_else(|| panic!("submit.sh printed '{ids}'"));
    println!("array job {array}, merge job {merge}");

    // Wait until neither job is queued or running.
    let t0 = Instant::now();
    loop {
        let q = Command::new("squeue").args(["-h", "-j", &format!("{array},{merge}"), "-o", "%i %T"]).env("SLURM_CONF", &conf).output().unwrap();
        let q = String::from_utf8_lossy(&q.stdout).to_string();
        if q.trim().is_empty() {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(600), "jobs still queued after 600 s:\n{q}\n{}{}", logs(&out), logs(&cdir));
        std::thread::sleep(Duration::from_millis(500));
    }
    println!("jobs done in {:.1} s", t0.elapsed().as_secs_f64());
    assert!(out.join("summary.parquet").exists(), "merge job wrote no summary:\n{}{}", logs(&out), logs(&cdir));
    // Every shard ran and wrote its own parts.
    let parts: Vec<String> = std::fs::read_dir(out.join("parts")).unwrap().flatten().map(|e| e.file_name().to_string_lossy().to_string()).collect();
    for s in ["s0000of0003", "s0001of0003", "s0002of0003"] {
        assert!(parts.iter().any(|p| p.starts_with(s) && p.ends_with(".summary.parquet")), "no part of shard {s}: {parts:?}\n{}", logs(&out));
    }

    // The local single-process run.
    let local = base.join("local");
    let o = Command::new(bin).args(["run", study.to_str().unwrap(), "--out", local.to_str().unwrap()]).env_remove("SLURM_ARRAY_TASK_ID").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (a, b) = (read(&local.join("summary.parquet")), read(&out.join("summary.parquet")));
    assert_eq!(a.height(), 10);
    let ranked = |d: &DataFrame| {
        let r = oilfilm::results::rank(d.clone().lazy(), "power_saving_w", false, Some("status == ok"), None).unwrap();
        let ids: Vec<i64> = r.column("candidate_id").unwrap().i64().unwrap().into_no_null_iter().collect();
        let ps: Vec<u64> = r.column("power_saving_w").unwrap().f64().unwrap().into_no_null_iter().map(f64::to_bits).collect();
        (ids, ps)
    };
    assert_eq!(ranked(&a), ranked(&b), "merged Slurm ranking differs from the local run");
    assert_same(&a, &b);
}

/// Every column but `wall_s`, floats by their bits (NaN equals NaN).
fn assert_same(a: &DataFrame, b: &DataFrame) {
    let names = |d: &DataFrame| d.get_column_names().iter().map(|s| s.to_string()).filter(|n| n != "wall_s").collect::<Vec<_>>();
    assert_eq!(names(a), names(b));
    for n in names(a) {
        let (x, y) = (a.column(&n).unwrap().as_materialized_series(), b.column(&n).unwrap().as_materialized_series());
        match (x.f64(), y.f64()) {
            (Ok(xf), Ok(yf)) => {
                let bits = |c: &Float64Chunked| c.iter().map(|v| v.map(f64::to_bits)).collect::<Vec<_>>();
                assert_eq!(bits(xf), bits(yf), "column {n} differs");
            }
            _ => assert!(x.equals_missing(y), "column {n} differs:\n{x}\n{y}"),
        }
    }
}
