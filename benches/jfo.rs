//! Gumbel / Swift–Stieber / JFO on the engine (issue #16): `studies/ice_chl.toml` at
//! 3000 rpm and three `studies/ice_hybrid_rules.toml` candidates, each run as a study
//! candidate (`run_case`, SOR, 90×21, 720 steps, one thread), printing h_min, p_max,
//! friction power, injected flow, cavitated fraction and wall time per candidate, and the
//! JFO / Gumbel cost ratio. `cargo bench --bench jfo` (add `-- quick` for a 36×9 grid).
//! The figures go to the README table.
use oilfilm::run::{Plan, cases, run_case};
use std::time::Instant;

fn with_cavitation(text: &str, cav: &str, grid: &str) -> String {
    text.lines()
        .map(|l| {
            let t = l.trim_start();
            if t.starts_with("cavitation =") {
                format!("cavitation = \"{cav}\"")
            } else if t.starts_with("grid =") {
                format!("grid = \"{grid}\"")
            } else if t.starts_with("speed_rpm =") {
                "speed_rpm = 3000".to_string()
            } else if cav == "jfo" && t.starts_with("include_conventional =") {
                // The picks are hybrid; a periodic JFO film's conventional bearing is refused.
                "include_conventional = false".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn main() {
    let quick = std::env::args().any(|a| a == "quick");
    let grid = if quick { "36x9" } else { "90x21" };
    let root = env!("CARGO_MANIFEST_DIR");
    let chl = std::fs::read_to_string(format!("{root}/studies/ice_chl.toml")).unwrap();
    let hyb = std::fs::read_to_string(format!("{root}/studies/ice_hybrid_rules.toml")).unwrap();
    // Three hybrid candidates: layout a (180°) R1 at 10 MPa, layout e (270°) R2 at 8 MPa,
    // layout f (180° + 225°) R4 at 12 MPa.
    let picks = ["a R1 10", "e R2 8", "f R4 12"];
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    println!("| candidate | model | h_min (µm) | p_max (MPa) | friction (W) | injected (l/min) | cavitated | cycles | film solves | wall (s) |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut cost = [0.0f64; 3];
    // Summed over the candidates that every model brings to a periodic orbit: a failure's
    // wall (a 30-cycle "not periodic") is not a candidate's cost.
    let mut cost_ok = [0.0f64; 3];
    for (study, filter) in [(&chl, None), (&hyb, Some(picks))] {
        let mut walls: Vec<[f64; 3]> = vec![];
        let mut ok: Vec<[bool; 3]> = vec![];
        for (m, cav) in ["gumbel", "reynolds", "jfo"].into_iter().enumerate() {
            let plan = Plan::from_str_named(&with_cavitation(study, cav, grid), "bench_jfo.toml").unwrap();
            let all = cases(&plan);
            let chosen: Vec<_> = all
                .into_iter()
                .filter(|c| match filter {
                    None => true,
                    // Labels read "<layout> <rule> <P_high>[/<P_low>] MPa <speed> rpm".
                    Some(p) => p.iter().any(|k| c.label.starts_with(&format!("{k} ")) || c.label.starts_with(&format!("{k}/"))),
                })
                .collect();
            for (i, c) in chosen.iter().enumerate() {
                let t = Instant::now();
                let o = pool.install(|| run_case(&plan, c));
                let wall = t.elapsed().as_secs_f64();
                if walls.len() <= i {
                    walls.push([0.0; 3]);
                    ok.push([false; 3]);
                }
                walls[i][m] = wall;
                ok[i][m] = o.result.is_ok();
                match &o.result {
                    Ok(r) => {
                        let n = r.samples.len() as f64;
                        let q: f64 = r.samples.iter().map(|s| s.film.q_inj_m3_s.iter().sum::<f64>()).sum::<f64>() / n * 6e4;
                        let cavf: f64 = r.samples.iter().map(|s| s.film.cavitated_fraction.unwrap_or(f64::NAN)).sum::<f64>() / n;
                        println!(
                            "| {} | {cav} | {:.3} | {:.2} | {:.2} | {q:.4} | {cavf:.3} | {} | {} | {wall:.2} |",
                            c.label,
                            r.h_min().0 * 1e6,
                            r.p_max().0 * 1e-6,
                            r.friction_power_avg_w(),
                            r.cycles,
                            r.film_solves
                        );
                    }
                    Err(e) => println!("| {} | {cav} | failed: {e} | | | | | | | {wall:.2} |", c.label),
                }
            }
        }
        for (w, k) in walls.iter().zip(&ok) {
            for m in 0..3 {
                cost[m] += w[m];
                if k.iter().all(|&b| b) {
                    cost_ok[m] += w[m];
                }
            }
        }
    }
    println!("total wall: Gumbel {:.2} s, Swift–Stieber {:.2} s, JFO {:.2} s: JFO / Gumbel = {:.2}", cost[0], cost[1], cost[2], cost[2] / cost[0]);
    println!("candidates ok in all three: Gumbel {:.2} s, Swift–Stieber {:.2} s, JFO {:.2} s: JFO / Gumbel = {:.2}", cost_ok[0], cost_ok[1], cost_ok[2], cost_ok[2] / cost_ok[0]);
}
