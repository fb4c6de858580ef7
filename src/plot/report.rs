//! `oilfilm report`: a self-contained HTML page of a results directory, with the ranked
//! table of the best candidates and the standard plots beside it.

use super::data::{Candidate, Results, f64_col, has, numeric_columns, ranked, study_name};
use super::{PlotError, PlotKind, PlotRequest, plot_with};
use polars::prelude::DataFrame;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Magnitudes below this print as 0 in the report's table. Its columns are in display
/// units (W, µm, MPa, %, mm/s, rpm, °), where 10⁻⁶ is far below anything the model
/// resolves: such values are round-off (e.g. the −0 injection power of a bearing that
/// injects nothing), not results.
pub const REPORT_ZERO: f64 = 1e-6;

/// How the report prints a number: "–" when not finite, "0" for zero, negative zero and
/// magnitudes below [`REPORT_ZERO`], else four significant figures at most (no decimals
/// from 1000 up, one from 10, three from 0.1, scientific notation below).
pub fn format_number(v: f64) -> String {
    if !v.is_finite() {
        return "–".into();
    }
    let a = v.abs();
    if a < REPORT_ZERO {
        return "0".into();
    }
    if a >= 1000.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 0.1 {
        format!("{v:.3}")
    } else {
        format!("{v:.3e}")
    }
}

fn cell(df: &DataFrame, col: &str, i: usize) -> String {
    let Ok(c) = df.column(col) else { return String::new() };
    if c.dtype().is_float() {
        return format_number(f64_col(df, "", col).ok().and_then(|v| v.get(i).copied()).unwrap_or(f64::NAN));
    }
    c.get(i).map(|v| v.to_string().trim_matches('"').to_string()).unwrap_or_default()
}

/// Writes `<out>/index.html` with the ranked table of the `top` best candidates and the
/// standard plots of the best few and of the conventional baseline; returns the page.
pub fn report(dir: &Path, out: &Path, top: usize) -> Result<PathBuf, PlotError> {
    let mut res = Results::open(dir)?;
    std::fs::create_dir_all(out).map_err(|source| PlotError::Io { path: out.to_path_buf(), source })?;
    let ranked = ranked(&res.candidates);
    let by_saving = has(&res.summary, "power_saving_w");
    let name = study_name(dir);

    // Which candidates get plots: the best three and the conventional baseline(s).
    let mut shown: Vec<Candidate> = ranked.iter().filter(|c| c.ok).take(3).cloned().collect();
    let baseline: Vec<Candidate> = res.candidates.iter().filter(|c| c.ok && c.layout.as_deref() == Some("conventional")).take(3).cloned().collect();
    for b in &baseline {
        if !shown.iter().any(|s| s.id == b.id) {
            shown.push(b.clone());
        }
    }
    let ids: Vec<i64> = shown.iter().map(|c| c.id).collect();

    let mut figures: Vec<(String, String)> = vec![];
    let mut notes: Vec<String> = vec![];
    if !ids.is_empty() {
        let mut kinds = vec![PlotKind::Orbit, PlotKind::Hmin, PlotKind::Pmax, PlotKind::Forces, PlotKind::Power];
        if res.timeseries_columns().map(|c| c.iter().any(|c| c.starts_with("needle_lift_um"))).unwrap_or(false) {
            kinds.push(PlotKind::Injector);
        }
        for k in kinds {
            let file = format!("{}.png", k.name());
            let mut req = PlotRequest::new(k);
            // The injector plot shows the candidates that ran an injector, which need not
            // be among the best few.
            req.candidates = if k == PlotKind::Injector { vec![] } else { ids.clone() };
            req.out = Some(out.join(&file));
            match plot_with(&mut res, &req) {
                Ok(_) => figures.push((file, k.name().to_string())),
                Err(e @ (PlotError::MissingColumns { .. } | PlotError::NoInjectorSignals { .. })) if k == PlotKind::Injector => notes.push(e.to_string()),
                Err(e) => return Err(e),
            }
        }
    } else {
        notes.push("no candidate succeeded: no plots".into());
    }
    if by_saving {
        const OUTPUTS: [&str; 20] = [
            "candidate_id",
            "speed_rpm",
            "h_min_um",
            "h_min_crank_deg",
            "p_max_mpa",
            "p_max_crank_deg",
            "film_force_max_n",
            "friction_power_w",
            "vrms_mm_s",
            "cycles",
            "film_solves",
            "wall_s",
            "power_saving_w",
            "power_saving_pct",
            "rank",
            "injection_power_w",
            "status",
            "error",
            "label",
            "layout",
        ];
        let x = numeric_columns(&res.summary).into_iter().find(|c| !OUTPUTS.contains(&c.as_str())).unwrap_or_else(|| "speed_rpm".into());
        let mut req = PlotRequest::new(PlotKind::Sweep);
        req.x = Some(x);
        req.out = Some(out.join("sweep.png"));
        match plot_with(&mut res, &req) {
            Ok(_) => figures.push(("sweep.png".into(), "sweep".into())),
            Err(e) => notes.push(format!("sweep plot: {e}")),
        }
    }

    // Ranked table.
    let cols: Vec<&str> = [
        "candidate_id",
        "label",
        "layout",
        "rule",
        "speed_rpm",
        "status",
        "h_min_um",
        "h_min_crank_deg",
        "p_max_mpa",
        "friction_power_w",
        "injection_power_w",
        "power_saving_w",
        "power_saving_pct",
        "vrms_mm_s",
    ]
    .into_iter()
    .filter(|c| has(&res.summary, c))
    .collect();
    let row_of: BTreeMap<i64, usize> = {
        let ids = f64_col(&res.summary, "summary.parquet", "candidate_id")?;
        ids.iter().enumerate().map(|(i, &v)| (v as i64, i)).collect()
    };
    let mut html = String::new();
    let _ = write!(
        html,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>oilfilm report: {n}</title>\n<style>\nbody{{font-family:'DejaVu Sans',sans-serif;margin:2em;color:#222}}\ntable{{border-collapse:collapse;font-size:0.9em}}\nth,td{{border:1px solid #ccc;padding:0.25em 0.6em;text-align:right}}\nth{{background:#eee}}\ntd.l{{text-align:left}}\ntr.shown{{background:#f3f8ff}}\nimg{{max-width:100%;border:1px solid #ddd;margin:0.5em 0}}\n</style></head><body>\n<h1>oilfilm report: {n}</h1>\n<p>Results directory <code>{d}</code>: {c} candidate(s), {f} failed. Ranked by {r}.</p>\n",
        n = html_escape(&name),
        d = html_escape(&dir.display().to_string()),
        c = res.candidates.len(),
        f = res.candidates.iter().filter(|c| !c.ok).count(),
        r = if by_saving { "power saving (power_saving_w), largest first" } else { "lowest film thickness over the cycle (h_min_um), thickest first" }
    );
    let _ = write!(html, "<h2>Top candidates</h2>\n<table>\n<tr><th>#</th>");
    for c in &cols {
        let _ = write!(html, "<th>{}</th>", html_escape(c));
    }
    html.push_str("</tr>\n");
    for (rank, c) in ranked.iter().take(top.max(1)).enumerate() {
        let i = row_of[&c.id];
        let _ = write!(html, "<tr{}><td>{}</td>", if ids.contains(&c.id) { " class=\"shown\"" } else { "" }, rank + 1);
        for col in &cols {
            let cl = if matches!(*col, "label" | "layout" | "rule" | "status") { " class=\"l\"" } else { "" };
            let _ = write!(html, "<td{cl}>{}</td>", html_escape(&cell(&res.summary, col, i)));
        }
        html.push_str("</tr>\n");
    }
    html.push_str("</table>\n");
    if !shown.is_empty() {
        let _ = writeln!(
            html,
            "<p>Plotted (highlighted): {}{}.</p>",
            shown.iter().map(|c| format!("#{} {}", c.id, html_escape(&c.label))).collect::<Vec<_>>().join("; "),
            if baseline.is_empty() { "" } else { " — including the conventional baseline" }
        );
    }
    let failed: Vec<&Candidate> = res.candidates.iter().filter(|c| !c.ok).collect();
    if !failed.is_empty() {
        html.push_str("<h2>Failed candidates</h2>\n<ul>\n");
        for c in failed {
            let _ = writeln!(html, "<li>#{} {}: {}</li>", c.id, html_escape(&c.label), html_escape(&c.error));
        }
        html.push_str("</ul>\n");
    }
    html.push_str("<h2>Plots</h2>\n");
    for (file, kind) in &figures {
        let _ = writeln!(html, "<h3>{}</h3>\n<img src=\"{}\" alt=\"{}\">", html_escape(kind), html_escape(file), html_escape(kind));
    }
    for n in &notes {
        let _ = writeln!(html, "<p><em>{}</em></p>", html_escape(n));
    }
    html.push_str("</body></html>\n");
    let page = out.join("index.html");
    std::fs::write(&page, html).map_err(|source| PlotError::Io { path: page.clone(), source })?;
    Ok(page)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_keep_four_significant_figures() {
        assert_eq!(format_number(171.73), "171.7");
        assert_eq!(format_number(-3897.4), "-3897");
        assert_eq!(format_number(6.6484), "6.648");
        assert_eq!(format_number(0.005), "5.000e-3");
        assert_eq!(format_number(f64::NAN), "–");
    }
}
