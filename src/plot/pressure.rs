//! Film pressure maps over the unwrapped bearing surface (Θ, z) with a colour bar, the
//! injection orifices drawn as rings.

use super::data::{OrificeMark, Results, orifice_marks, select, stored_study, study_name};
use super::figure::{Body, DrawResult, FONT, Figure, Sizes, Ticked, colormap, de, draw_legend, nice_ticks, padded_range, save, tick_label};
use super::{PlotError, PlotRequest};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// A pressure field on a (Θ, z) grid.
#[derive(Debug, Clone)]
pub(super) struct Field {
    theta_deg: Vec<f64>,
    z_mm: Vec<f64>,
    /// Row-major: `p_mpa[k * theta_deg.len() + j]` at (Θ_j, z_k).
    p_mpa: Vec<f64>,
    orifices: Vec<OrificeMark>,
}

/// Cell edges around node coordinates (midpoints, clamped to the end nodes).
fn cell_edges(x: &[f64]) -> Vec<f64> {
    let n = x.len();
    let mut e = Vec::with_capacity(n + 1);
    e.push(x[0]);
    for i in 1..n {
        e.push(0.5 * (x[i - 1] + x[i]));
    }
    e.push(x[n - 1]);
    e
}

impl Body for Field {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>, sz: Sizes) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        draw_field(area, self, sz)
    }
}

fn draw_field<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, f: &Field, sz: Sizes) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (nt, nz) = (f.theta_deg.len(), f.z_mm.len());
    let (w, _) = area.dim_in_pixel();
    let bar_w = (sz.label * 6.0) as u32;
    let (main, bar) = area.split_horizontally(w.saturating_sub(bar_w));
    let (p0, p1) = {
        let (lo, hi) = padded_range(f.p_mpa.iter().copied(), true);
        let hi_data = f.p_mpa.iter().copied().filter(|v| v.is_finite()).fold(f64::NEG_INFINITY, f64::max);
        let lo_data = f.p_mpa.iter().copied().filter(|v| v.is_finite()).fold(f64::INFINITY, f64::min);
        if hi_data > lo_data { (lo_data.min(0.0), hi_data) } else { (lo, hi) }
    };
    let norm = |p: f64| (p - p0) / (p1 - p0);
    let (t0, t1) = (f.theta_deg[0], f.theta_deg[nt - 1]);
    let (z0, z1) = (f.z_mm[0], f.z_mm[nz - 1]);
    let xt: Vec<f64> = if t1 - t0 > 180.0 { (0..=8).map(|i| i as f64 * 45.0).filter(|v| *v >= t0 - 1e-9 && *v <= t1 + 1e-9).collect() } else { nice_ticks(t0, t1, 8) };
    let yt = nice_ticks(z0, z1, 6);
    let mut chart = ChartBuilder::on(&main)
        .margin(12)
        .x_label_area_size(sz.label * 2.8)
        .y_label_area_size(sz.label * 4.2)
        .build_cartesian_2d((t0..t1).ticked(xt.clone()), (z0..z1).ticked(yt.clone()))
        .map_err(de)?;
    let (te, ze) = (cell_edges(&f.theta_deg), cell_edges(&f.z_mm));
    chart
        .draw_series((0..nz).flat_map(|k| {
            let (te, ze) = (&te, &ze);
            (0..nt).map(move |j| {
                let p = f.p_mpa[k * nt + j];
                Rectangle::new([(te[j], ze[k]), (te[j + 1], ze[k + 1])], colormap(norm(p)).filled())
            })
        }))
        .map_err(de)?;
    chart
        .configure_mesh()
        .x_desc("bearing angle Θ, °")
        .y_desc("axial position z, mm")
        .label_style((FONT, sz.tick))
        .axis_desc_style((FONT, sz.label))
        .bold_line_style(WHITE.mix(0.25))
        .x_label_formatter(&|v| tick_label(*v, &xt))
        .y_label_formatter(&|v| tick_label(*v, &yt))
        .draw()
        .map_err(de)?;
    if !f.orifices.is_empty() {
        let rad = (sz.line * 3 + 2) as i32;
        let s = chart
            .draw_series(
                f.orifices
                    .iter()
                    .map(|o| EmptyElement::at((o.theta_deg, o.z_mm)) + Circle::new((0, 0), rad, WHITE.stroke_width(sz.line + 1)) + Circle::new((0, 0), rad + sz.line as i32, BLACK.stroke_width(1))),
            )
            .map_err(de)?;
        let lw = sz.line + 1;
        s.label("injection orifice").legend(move |(x, y)| Circle::new((x + 10, y), 6, BLACK.stroke_width(lw)));
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight, sz)?;
    }
    // Colour bar.
    let bt = nice_ticks(p0, p1, 6);
    let mut cb = ChartBuilder::on(&bar)
        .margin_top(12 + (sz.label * 2.0) as u32)
        .margin_bottom(12 + (sz.label * 2.8) as u32)
        .margin_left(6)
        .margin_right(6)
        .set_label_area_size(LabelAreaPosition::Right, sz.label * 3.6)
        .build_cartesian_2d(0.0..1.0, (p0..p1).ticked(bt.clone()))
        .map_err(de)?;
    let n = 256;
    cb.draw_series((0..n).map(|i| {
        let (a, b) = (p0 + (p1 - p0) * i as f64 / n as f64, p0 + (p1 - p0) * (i + 1) as f64 / n as f64);
        Rectangle::new([(0.0, a), (1.0, b)], colormap(norm(0.5 * (a + b))).filled())
    }))
    .map_err(de)?;
    cb.configure_mesh().disable_x_mesh().disable_y_mesh().x_labels(0).label_style((FONT, sz.tick)).axis_desc_style((FONT, sz.label)).y_label_formatter(&|v| tick_label(*v, &bt)).draw().map_err(de)?;
    bar.draw(&Text::new("p, MPa", (6, 12), (FONT, sz.label).into_font())).map_err(de)?;
    Ok(())
}

/// Builds a (Θ, z) field from long-format rows, one per node.
fn field_from_rows(theta: &[f64], z: &[f64], p: &[f64]) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>), PlotError> {
    let uniq = |v: &[f64]| {
        let mut u: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        u.sort_by(f64::total_cmp);
        u.dedup_by(|a, b| (*a - *b).abs() <= 1e-9 * (1.0 + b.abs()));
        u
    };
    let (ut, uz) = (uniq(theta), uniq(z));
    let mut field = vec![f64::NAN; ut.len() * uz.len()];
    let find = |u: &[f64], x: f64| u.iter().position(|&v| (v - x).abs() <= 1e-9 * (1.0 + x.abs()));
    for i in 0..p.len() {
        if let (Some(j), Some(k)) = (find(&ut, theta[i]), find(&uz, z[i])) {
            field[k * ut.len() + j] = p[i];
        }
    }
    Ok((ut, uz, field))
}

/// The `pressure` figure: the field of one candidate at the saved crank angle nearest the
/// requested one (default: that of its p_max).
pub(super) fn pressure_figure(res: &mut Results, req: &PlotRequest) -> Result<Figure<Field>, PlotError> {
    let path = res.dir.join("fields.parquet");
    if !path.is_file() {
        return Err(PlotError::NoFields { path });
    }
    let sel = select(&res.candidates, &req.candidates)?;
    if sel.len() > 1 && !req.candidates.is_empty() {
        return Err(PlotError::BadRequest("plot 'pressure' shows one candidate: give one --candidate".into()));
    }
    let cand = sel[0].clone();
    let rows = res.field_rows(&cand, req.crank_deg.or(Some(cand.p_max_crank_deg).filter(|v| v.is_finite())))?;
    let (t, zz, f) = field_from_rows(&rows.theta_deg, &rows.z_mm, &rows.p_mpa)?;
    let title = format!("{}: film pressure, {} at θc = {:.1}°", study_name(&res.dir), cand.label, rows.crank_deg);
    // Without a stored study the field's axial extent is the bearing width (z₀ = 0, z_n = L).
    let width_mm = zz.last().copied().zip(zz.first().copied()).map(|(b, a)| b - a);
    let orifices = orifice_marks(&res.summary, stored_study(&res.dir).as_ref(), cand.id, width_mm)?;
    field_figure(&t, &zz, &f, &orifices, title)
}

/// A pressure figure of a (Θ, z) field, checking its shape.
fn field_figure(theta_deg: &[f64], z_mm: &[f64], p_mpa: &[f64], orifices: &[OrificeMark], title: String) -> Result<Figure<Field>, PlotError> {
    let (nt, nz) = (theta_deg.len(), z_mm.len());
    if nt < 2 || nz < 2 {
        return Err(PlotError::BadRequest(format!("pressure field needs at least 2x2 nodes, got {nt}x{nz}")));
    }
    if p_mpa.len() != nt * nz {
        return Err(PlotError::BadRequest(format!("pressure field has {} values, expected n_theta·n_z = {nt}·{nz} = {}", p_mpa.len(), nt * nz)));
    }
    let increasing = |v: &[f64]| v.windows(2).all(|w| w[1] > w[0]);
    if !increasing(theta_deg) || !increasing(z_mm) {
        return Err(PlotError::BadRequest("pressure field: theta_deg and z_mm must be strictly increasing".into()));
    }
    Ok(Figure { title, body: Field { theta_deg: theta_deg.to_vec(), z_mm: z_mm.to_vec(), p_mpa: p_mpa.to_vec(), orifices: orifices.to_vec() } })
}

/// Renders a film pressure map over the unwrapped bearing surface to `out` (.png or .svg)
/// at `width`×`height` px: bearing angles `theta_deg` in °, axial positions `z_mm` in mm
/// (both strictly increasing), pressures `p_mpa` in MPa, row-major,
/// `p_mpa[k * theta_deg.len() + j]` at (Θ_j, z_k); orifices are drawn as rings.
#[allow(clippy::too_many_arguments)] // the field, its orifices, and the image: title, file and size
pub fn render_pressure_field(theta_deg: &[f64], z_mm: &[f64], p_mpa: &[f64], orifices: &[OrificeMark], title: &str, out: &Path, width: u32, height: u32) -> Result<(), PlotError> {
    save(&field_figure(theta_deg, z_mm, p_mpa, orifices, title.to_string())?, out, width, height)
}
