//! The `injector` figure (thesis Fig. 6.34): needle lift, piezo stroke, injection pressure
//! and flow against the crank angle, one series per orifice row.

use super::data::{Candidate, Results, Trace, injector_columns, study_name};
use super::figure::Figure;
use super::series::{Line, Panels, crank_panel, trace_line};
use super::{PlotError, PlotKind};

/// The injector figure of the selected candidates; fails when none of them ran an
/// injector model.
pub(super) fn injector_figure(res: &mut Results, sel: &[Candidate]) -> Result<Figure<Panels>, PlotError> {
    let name = study_name(&res.dir);
    let cycle = res.cycle_deg()?;
    let multi = sel.len() > 1;
    let ic = injector_columns(&res.timeseries_columns()?)?;
    let mut cols: Vec<&str> = vec![];
    for c in ic.needle.iter().chain(&ic.piezo).chain(&ic.p).chain(&ic.q) {
        cols.push(c.as_str());
    }
    let tr = res.traces(sel, PlotKind::Injector, &cols)?;
    // Candidates that ran without an injector model (prescribed pressures, or the
    // conventional bearing) have empty injector columns; they still show their
    // P_inj and Q_inj, for comparison with the coupled injector (Fig. 6.34).
    let signals = |t: &Trace| ic.needle.iter().any(|c| t.col(c).iter().any(|v| v.is_finite()));
    if !tr.iter().any(signals) {
        let with: Vec<String> = res.injector_candidates()?.iter().map(|c| format!("{} ({})", c.id, c.label)).collect();
        return Err(PlotError::NoInjectorSignals {
            candidates: tr.iter().map(|t| format!("{} ({})", t.cand.id, t.cand.label)).collect::<Vec<_>>().join(", "),
            with_signals: if with.is_empty() { "none".into() } else { with.join(", ") },
        });
    }
    let angles: Vec<Vec<f64>> = tr.iter().map(|t| res.orifice_angles(t.cand.id)).collect();
    // One series per orifice row; rows are told apart by colour for one candidate
    // and by dashes (rows ≥ 1) under the candidate's colour for several.
    let rows = |cs: &[String]| -> Vec<Line> {
        let mut v = vec![];
        for (i, t) in tr.iter().enumerate() {
            let n = cs.iter().filter(|c| t.col(c).iter().any(|x| x.is_finite())).count();
            for (r, c) in cs.iter().enumerate() {
                if !t.col(c).iter().any(|x| x.is_finite()) {
                    continue;
                }
                let row = match angles[i].get(r) {
                    Some(a) => format!("row {r} (Θ = {a}°)"),
                    None => format!("row {r}"),
                };
                let label = match (multi, n > 1) {
                    (true, true) => format!("{}, {row}", t.cand.label),
                    (false, true) => format!("orifice {row}"),
                    _ => t.cand.label.clone(),
                };
                let mut l = trace_line(t, c, if multi { i } else { r }, label, 1.0);
                l.dashed = multi && r > 0;
                v.push(l);
            }
        }
        v
    };
    let mut panels = vec![
        crank_panel("needle lift x_iv, µm", cycle, rows(&ic.needle), true),
        crank_panel("piezo stroke x_pz, µm", cycle, rows(&ic.piezo), true),
        crank_panel("injection pressure P_inj, MPa", cycle, rows(&ic.p), true),
    ];
    if !ic.q.is_empty() {
        panels.push(crank_panel("injection flow Q_inj, l/min", cycle, rows(&ic.q), true));
    }
    Ok(Figure { title: format!("{name}: injector"), body: Panels(panels) })
}
