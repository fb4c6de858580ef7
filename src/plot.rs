//! Figures of a study's results (PNG or SVG) and a self-contained HTML report.
//!
//! The look follows chapter 6 of the thesis: journal-centre orbits inside the clearance
//! circle with the crank angle marked every 90° (Fig. 6.6, 6.17), minimum film thickness and
//! peak pressure against crank angle with several candidates overlaid (Fig. 6.8, 6.12,
//! 6.15), film force components and friction power over the cycle (Fig. 6.5c, d), the film
//! pressure over the unwrapped bearing surface (Θ, z), and, for design sweeps, the power
//! saving against a design parameter with its Pareto front against the lowest h_min.
//!
//! Data in: the `oilfilm run` output directory (`summary.parquet`, `timeseries.parquet`,
//! optionally `fields.parquet`). A plot that needs a column the run did not write says
//! which columns are missing; nothing here guesses.
//!
//! Text is drawn with DejaVu Sans embedded in the binary (`assets/fonts/`), registered with
//! plotters' `ab_glyph` font table, so PNGs look the same on any machine. SVG files name the
//! font family (`sans-serif`) and leave the glyphs to the viewer.

use crate::results::{read_parquet, ResultsError};
use plotters::coord::Shift;
use plotters::prelude::*;
use polars::prelude::{DataFrame, DataType};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::Once;
use thiserror::Error;

static FONT_TTF: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
const FONT: &str = "sans-serif";

/// The message a `pressure` plot gives when the run saved no pressure fields.
pub const NO_FIELDS: &str = "pressure fields were not saved for this run (study setting output.pressure_fields)";

#[derive(Debug, Error)]
pub enum PlotError {
    #[error(transparent)]
    Results(#[from] ResultsError),
    #[error("{path}: not found — {hint}")]
    MissingFile { path: PathBuf, hint: String },
    #[error("{NO_FIELDS}: {path} is absent")]
    NoFields { path: PathBuf },
    #[error("plot '{kind}' needs column(s) {missing} in {table}, which this run did not write{hint}")]
    MissingColumns { kind: String, table: String, missing: String, hint: String },
    #[error("unknown candidate id {id}: {table} has candidate ids {available}")]
    UnknownCandidate { id: i64, table: String, available: String },
    #[error("candidate {id} ({label}) failed, so it has no time series to plot: {error}")]
    CandidateFailed { id: i64, label: String, error: String },
    #[error("plot 'injector': candidate(s) {candidates} ran without an injector model (prescribed injection pressures or no orifice rows), so their needle and piezo columns are empty; candidates with injector signals: {with_signals}")]
    NoInjectorSignals { candidates: String, with_signals: String },
    #[error("{0}")]
    BadRequest(String),
    #[error("{table}: column {column}: {message}")]
    Column { table: String, column: String, message: String },
    #[error("drawing {path}: {message}")]
    Draw { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
}

/// The kinds of plot `oilfilm plot --kind` draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlotKind {
    Orbit,
    Hmin,
    Pmax,
    Forces,
    Power,
    Injector,
    Pressure,
    Sweep,
}

impl PlotKind {
    pub const ALL: [PlotKind; 8] =
        [PlotKind::Orbit, PlotKind::Hmin, PlotKind::Pmax, PlotKind::Forces, PlotKind::Power, PlotKind::Injector, PlotKind::Pressure, PlotKind::Sweep];
    pub fn name(self) -> &'static str {
        match self {
            PlotKind::Orbit => "orbit",
            PlotKind::Hmin => "hmin",
            PlotKind::Pmax => "pmax",
            PlotKind::Forces => "forces",
            PlotKind::Power => "power",
            PlotKind::Injector => "injector",
            PlotKind::Pressure => "pressure",
            PlotKind::Sweep => "sweep",
        }
    }
}

impl std::fmt::Display for PlotKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for PlotKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        PlotKind::ALL
            .into_iter()
            .find(|k| k.name() == s.to_ascii_lowercase())
            .ok_or_else(|| format!("unknown plot kind '{s}': one of {}", PlotKind::ALL.map(|k| k.name()).join(", ")))
    }
}

/// What to plot and how big.
#[derive(Debug, Clone)]
pub struct PlotRequest {
    pub kind: PlotKind,
    /// Candidate ids; empty: all (the best few when there are many).
    pub candidates: Vec<i64>,
    /// Output file (.png or .svg); `None`: `<dir>/<kind>.png`.
    pub out: Option<PathBuf>,
    pub width: u32,
    pub height: u32,
    /// `sweep`: the design parameter (summary column) on the x axis.
    pub x: Option<String>,
    /// `pressure`: crank angle of the field (nearest saved one); default: that of p_max.
    pub crank_deg: Option<f64>,
}

impl PlotRequest {
    pub fn new(kind: PlotKind) -> Self {
        PlotRequest { kind, candidates: vec![], out: None, width: 1200, height: 800, x: None, crank_deg: None }
    }
}

/// An orifice drawn on a pressure map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrificeMark {
    pub theta_deg: f64,
    pub z_mm: f64,
    pub diameter_mm: f64,
}

// ---------------------------------------------------------------------------------------
// Figures: plain data, drawn on any plotters backend.

#[derive(Debug, Clone)]
struct Line {
    name: String,
    color: usize,
    points: Vec<(f64, f64)>,
    /// Dashed (second and later orifice rows of one candidate).
    dashed: bool,
}

#[derive(Debug, Clone)]
struct Panel {
    x_label: String,
    y_label: String,
    x_range: (f64, f64),
    x_ticks: Vec<f64>,
    lines: Vec<Line>,
    include_zero: bool,
}

#[derive(Debug, Clone)]
struct Orbit {
    name: String,
    color: usize,
    clearance_um: f64,
    /// (crank °, x µm, y µm), sorted by crank angle.
    points: Vec<(f64, f64, f64)>,
}

#[derive(Debug, Clone)]
struct Field {
    theta_deg: Vec<f64>,
    z_mm: Vec<f64>,
    p_mpa: Vec<f64>,
    orifices: Vec<OrificeMark>,
}

#[derive(Debug, Clone)]
struct SweepPoint {
    x: f64,
    h_min_um: f64,
    saving_w: f64,
    label: String,
    group: usize,
}

#[derive(Debug, Clone)]
struct Sweep {
    x_label: String,
    groups: Vec<String>,
    points: Vec<SweepPoint>,
    n_labelled: usize,
}

#[derive(Debug, Clone)]
enum Body {
    Panels(Vec<Panel>),
    Orbits { orbits: Vec<Orbit>, cycle_deg: f64 },
    Field(Field),
    Sweep(Sweep),
}

#[derive(Debug, Clone)]
struct Figure {
    title: String,
    body: Body,
}

const PALETTE: [(u8, u8, u8); 10] = [
    (31, 119, 180),
    (214, 39, 40),
    (44, 160, 44),
    (255, 127, 14),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
];

fn color(i: usize) -> RGBColor {
    let (r, g, b) = PALETTE[i % PALETTE.len()];
    RGBColor(r, g, b)
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is compiled in; failing to parse it is a build defect, not a user error.
        if plotters::style::register_font(FONT, FontStyle::Normal, FONT_TTF).is_err() {
            panic!("embedded DejaVuSans.ttf does not parse");
        }
    });
}

/// Font sizes for a figure of this size.
#[derive(Clone, Copy)]
struct Sizes {
    title: f64,
    label: f64,
    tick: f64,
    legend: f64,
    small: f64,
    line: u32,
}

impl Sizes {
    fn for_px(w: u32, h: u32) -> Sizes {
        let s = (w as f64 / 1200.0).min(h as f64 / 800.0).clamp(0.45, 4.0);
        Sizes { title: 26.0 * s, label: 19.0 * s, tick: 16.0 * s, legend: 16.0 * s, small: 13.0 * s, line: (2.0 * s).round().max(1.0) as u32 }
    }
}

/// "Nice" tick positions covering [lo, hi] with about `n` intervals.
fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|i| i as f64 * step).map(|v| if v.abs() < step * 1e-9 { 0.0 } else { v }).collect()
}

fn tick_label(v: f64, ticks: &[f64]) -> String {
    let step = if ticks.len() > 1 { (ticks[1] - ticks[0]).abs() } else { 1.0 };
    let dec = (0..6).find(|&d| {
        let x = step * 10f64.powi(d as i32);
        (x - x.round()).abs() < 1e-6 * x.max(1.0)
    });
    format!("{:.*}", dec.unwrap_or(6), v)
}

fn crank_ticks(cycle: f64) -> Vec<f64> {
    (0..=(cycle / 90.0).round() as usize).map(|i| i as f64 * 90.0).collect()
}

/// A linear f64 axis with given tick positions (plotters' `WithKeyPoints` cannot take a
/// label formatter).
#[derive(Debug, Clone)]
struct Axis {
    lo: f64,
    hi: f64,
    ticks: Vec<f64>,
}

trait Ticked {
    fn ticked(self, ticks: Vec<f64>) -> Axis;
}

impl Ticked for std::ops::Range<f64> {
    fn ticked(self, ticks: Vec<f64>) -> Axis {
        Axis { lo: self.start, hi: self.end, ticks }
    }
}

impl Ranged for Axis {
    type FormatOption = plotters::coord::ranged1d::DefaultFormatting;
    type ValueType = f64;
    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let t = (v - self.lo) / (self.hi - self.lo);
        limit.0 + (t * (limit.1 - limit.0) as f64).round() as i32
    }
    fn key_points<H: plotters::coord::ranged1d::KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() { vec![] } else { self.ticks.iter().copied().filter(|t| *t >= self.lo - 1e-9 * (self.hi - self.lo).abs() && *t <= self.hi + 1e-9 * (self.hi - self.lo).abs()).collect() }
    }
    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

/// Padded data range of `vals` (finite values only).
fn padded_range(vals: impl Iterator<Item = f64>, include_zero: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if include_zero {
        lo = lo.min(0.0);
        hi = hi.max(0.0);
    }
    if hi - lo < 1e-12 * (1.0 + hi.abs()) {
        let d = 0.5 * hi.abs().max(1e-9);
        return (lo - d, hi + d);
    }
    let pad = 0.05 * (hi - lo);
    (if include_zero && lo == 0.0 { 0.0 } else { lo - pad }, hi + pad)
}

/// Splits a polyline at non-finite points.
fn segments(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    let mut out = vec![];
    let mut cur = vec![];
    for &(x, y) in points {
        if x.is_finite() && y.is_finite() {
            cur.push((x, y));
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

type DrawResult = Result<(), String>;

fn de<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

fn draw_figure<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (w, h) = root.dim_in_pixel();
    let sz = Sizes::for_px(w, h);
    root.fill(&WHITE).map_err(de)?;
    let area = root.titled(&fig.title, (FONT, sz.title)).map_err(de)?;
    match &fig.body {
        Body::Panels(panels) => {
            let n = panels.len().max(1);
            let names = |p: &Panel| p.lines.iter().map(|l| l.name.clone()).collect::<Vec<_>>();
            for (i, (p, a)) in panels.iter().zip(area.split_evenly((n, 1))).enumerate() {
                // One legend for panels that show the same series; the crank-angle label
                // under the lowest panel only.
                let legend = i == 0 || names(p) != names(&panels[i - 1]);
                draw_panel(&a, p, sz, legend, i + 1 == n)?;
            }
        }
        Body::Orbits { orbits, cycle_deg } => draw_orbits(&area, orbits, *cycle_deg, sz)?,
        Body::Field(f) => draw_field(&area, f, sz)?,
        Body::Sweep(s) => draw_sweep(&area, s, sz)?,
    }
    root.present().map_err(de)
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel, sz: Sizes, legend: bool, x_desc: bool) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (y0, y1) = padded_range(p.lines.iter().flat_map(|l| l.points.iter().map(|q| q.1)), p.include_zero);
    let yt = nice_ticks(y0, y1, 6);
    let xt = p.x_ticks.clone();
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .margin_right(25)
        .x_label_area_size(sz.label * if x_desc { 2.8 } else { 1.5 })
        .y_label_area_size(sz.label * 4.6)
        .build_cartesian_2d((p.x_range.0..p.x_range.1).ticked(xt.clone()), (y0..y1).ticked(yt.clone()))
        .map_err(de)?;
    chart
        .configure_mesh()
        .x_desc(if x_desc { p.x_label.as_str() } else { "" })
        .y_desc(p.y_label.as_str())
        .label_style((FONT, sz.tick))
        .axis_desc_style((FONT, sz.label))
        .bold_line_style(BLACK.mix(0.12))
        .x_label_formatter(&|v| tick_label(*v, &xt))
        .y_label_formatter(&|v| tick_label(*v, &yt))
        .draw()
        .map_err(de)?;
    for l in &p.lines {
        let c = color(l.color);
        let style = c.stroke_width(sz.line);
        for (i, seg) in segments(&l.points).into_iter().enumerate() {
            let s = if l.dashed {
                let d = (4 * sz.line + 2) as i32;
                chart.draw_series(DashedLineSeries::new(seg, d, d, style)).map_err(de)?
            } else {
                chart.draw_series(LineSeries::new(seg, style)).map_err(de)?
            };
            if i == 0 {
                let lw = sz.line + 1;
                let w = if l.dashed { 9 } else { 22 };
                s.label(l.name.as_str()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + w, y)], c.stroke_width(lw)));
            }
        }
    }
    if legend && !p.lines.is_empty() {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.5))
            .label_font((FONT, sz.legend))
            .draw()
            .map_err(de)?;
    }
    Ok(())
}

/// Point of an orbit at crank angle `deg` (linear interpolation, cyclic).
fn orbit_at(points: &[(f64, f64, f64)], deg: f64, cycle: f64) -> Option<(f64, f64)> {
    let n = points.len();
    if n == 0 {
        return None;
    }
    for i in 0..n {
        let (a, b) = (points[i], points[(i + 1) % n]);
        let (ca, mut cb) = (a.0, b.0);
        if cb < ca {
            cb += cycle;
        }
        let mut d = deg;
        if d < ca {
            d += cycle;
        }
        if d >= ca && d <= cb && cb > ca {
            let t = (d - ca) / (cb - ca);
            return Some((a.1 + t * (b.1 - a.1), a.2 + t * (b.2 - a.2)));
        }
    }
    None
}

fn draw_orbits<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, orbits: &[Orbit], cycle: f64, sz: Sizes) -> DrawResult
where
    DB::ErrorType: 'static,
{
    // A square plotting area, so that the clearance circle is a circle.
    // Equal µm per pixel on both axes: the shorter side of the plotting area spans the
    // circle, the longer one gets the wider range (and the legend).
    let (w, h) = area.dim_in_pixel();
    let (ml, mb, m) = ((sz.label * 4.6) as u32, (sz.label * 2.8) as u32, 12u32);
    let pw = w.saturating_sub(ml + 2 * m + 13).max(50) as f64;
    let ph = h.saturating_sub(mb + 2 * m).max(50) as f64;
    let cmax = orbits.iter().map(|o| o.clearance_um).filter(|c| c.is_finite()).fold(0.0, f64::max);
    let reach = orbits.iter().flat_map(|o| o.points.iter().map(|p| p.1.hypot(p.2))).filter(|r| r.is_finite()).fold(0.0, f64::max);
    let r = 1.08 * cmax.max(reach).max(1e-9);
    let (rx, ry) = if pw >= ph { (r * pw / ph, r) } else { (r, r * ph / pw) };
    let step = {
        let t = nice_ticks(-r, r, 8);
        if t.len() > 1 { t[1] - t[0] } else { r }
    };
    let ticks_for = |half: f64| -> Vec<f64> { let n = (half / step).floor() as i64; (-n..=n).map(|i| i as f64 * step).collect() };
    let (xt, yt) = (ticks_for(rx), ticks_for(ry));
    let mut chart = ChartBuilder::on(area)
        .margin(m)
        .margin_right(m + 13)
        .x_label_area_size(mb)
        .y_label_area_size(ml)
        .build_cartesian_2d((-rx..rx).ticked(xt.clone()), (-ry..ry).ticked(yt.clone()))
        .map_err(de)?;
    chart
        .configure_mesh()
        .x_desc("x, µm")
        .y_desc("y, µm")
        .label_style((FONT, sz.tick))
        .axis_desc_style((FONT, sz.label))
        .bold_line_style(BLACK.mix(0.12))
        .x_label_formatter(&|v| tick_label(*v, &xt))
        .y_label_formatter(&|v| tick_label(*v, &yt))
        .draw()
        .map_err(de)?;
    // Clearance circle(s): one in black when all candidates share the clearance.
    let mut cs: Vec<(f64, Option<usize>)> = vec![];
    let same = orbits.iter().all(|o| (o.clearance_um - cmax).abs() <= 0.01 * cmax);
    if same {
        cs.push((cmax, None));
    } else {
        cs.extend(orbits.iter().map(|o| (o.clearance_um, Some(o.color))));
    }
    for (c, col) in cs {
        if !(c.is_finite() && c > 0.0) {
            continue;
        }
        let pts: Vec<(f64, f64)> = (0..=360).map(|i| (i as f64).to_radians()).map(|t| (c * t.cos(), c * t.sin())).collect();
        let style = match col {
            None => BLACK.stroke_width(sz.line),
            Some(i) => color(i).mix(0.6).stroke_width(1),
        };
        let s = chart.draw_series(LineSeries::new(pts, style)).map_err(de)?;
        if col.is_none() {
            s.label(format!("clearance circle, c = {c:.1} µm")).legend(|(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], BLACK.stroke_width(2)));
        }
    }
    let mut all_marks: Vec<(f64, (f64, f64), usize)> = vec![];
    for o in orbits {
        let c = color(o.color);
        let mut pts: Vec<(f64, f64)> = o.points.iter().map(|p| (p.1, p.2)).collect();
        if let Some(&f) = pts.first() {
            pts.push(f);
        }
        let lw = sz.line + 1;
        for (i, seg) in segments(&pts).into_iter().enumerate() {
            let s = chart.draw_series(LineSeries::new(seg, c.stroke_width(sz.line))).map_err(de)?;
            if i == 0 {
                s.label(o.name.as_str()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], c.stroke_width(lw)));
            }
        }
        let rad = (sz.line * 2 + 1) as i32;
        let marks: Vec<(f64, (f64, f64))> = crank_ticks(cycle)
            .into_iter()
            .filter(|d| *d < cycle - 1e-9)
            .filter_map(|d| orbit_at(&o.points, d, cycle).map(|p| (d, p)))
            .collect();
        chart.draw_series(marks.iter().map(|&(_, p)| Circle::new(p, rad, c.filled()))).map_err(de)?;
        all_marks.extend(marks.into_iter().map(|(d, p)| (d, p, o.color)));
    }
    // Crank-angle labels; one label stands for marks of the same angle that lie close
    // together (overlaid candidates), so that labels do not pile up.
    let rad = (sz.line * 2 + 1) as i32;
    let (fw, fh) = (sz.small * 3.5, sz.small * 2.0);
    let px: Vec<(f64, (i32, i32), usize)> = all_marks.iter().map(|&(d, p, ci)| (d, chart.backend_coord(&p), ci)).collect();
    let mut placed: Vec<(i32, i32)> = vec![];
    let mut labels = vec![];
    for (&(d, p, ci), &(_, q, _)) in all_marks.iter().zip(&px) {
        if placed.iter().any(|r| ((r.0 - q.0) as f64).abs() < fw && ((r.1 - q.1) as f64).abs() < fh) {
            continue;
        }
        placed.push(q);
        // Black when the label also stands for another candidate's mark of that angle.
        let shared = px.iter().any(|&(d2, r, c2)| d2 == d && c2 != ci && ((r.0 - q.0) as f64).hypot((r.1 - q.1) as f64) < 2.0 * fw);
        labels.push((d, p, if shared { None } else { Some(ci) }));
    }
    for (d, p, ci) in labels {
        let col = ci.map(color).unwrap_or(BLACK);
        let font = (FONT, sz.small).into_font().color(&col);
        chart.draw_series(std::iter::once(EmptyElement::at(p) + Text::new(format!("{d:.0}°"), (rad + 2, -(rad + 2) - sz.small as i32), font))).map_err(de)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.5))
        .label_font((FONT, sz.legend))
        .draw()
        .map_err(de)?;
    Ok(())
}

/// Viridis-like colour map, t in [0, 1].
fn colormap(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 9] = [
        (68.0, 1.0, 84.0),
        (71.0, 44.0, 122.0),
        (59.0, 81.0, 139.0),
        (44.0, 113.0, 142.0),
        (33.0, 144.0, 141.0),
        (39.0, 173.0, 129.0),
        (92.0, 200.0, 99.0),
        (170.0, 220.0, 50.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let x = t * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |u: f64, v: f64| (u + f * (v - u)).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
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
            .draw_series(f.orifices.iter().map(|o| {
                EmptyElement::at((o.theta_deg, o.z_mm))
                    + Circle::new((0, 0), rad, WHITE.stroke_width(sz.line + 1))
                    + Circle::new((0, 0), rad + sz.line as i32, BLACK.stroke_width(1))
            }))
            .map_err(de)?;
        let lw = sz.line + 1;
        s.label("injection orifice").legend(move |(x, y)| Circle::new((x + 10, y), 6, BLACK.stroke_width(lw)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.5))
            .label_font((FONT, sz.legend))
            .draw()
            .map_err(de)?;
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
    cb.configure_mesh()
        .disable_x_mesh()
        .disable_y_mesh()
        .x_labels(0)
        .label_style((FONT, sz.tick))
        .axis_desc_style((FONT, sz.label))
        .y_label_formatter(&|v| tick_label(*v, &bt))
        .draw()
        .map_err(de)?;
    bar.draw(&Text::new("p, MPa", (6, 12), (FONT, sz.label).into_font())).map_err(de)?;
    Ok(())
}

/// A text label's box in pixels: top-left corner (`x`, `y`, y downwards), width, height.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LabelBox {
    pub x: i32,
    pub y: i32,
    pub w: i32,
    pub h: i32,
}

impl LabelBox {
    /// Whether the two boxes share interior area (touching edges do not count).
    pub fn intersects(&self, o: &LabelBox) -> bool {
        self.x < o.x + o.w && o.x < self.x + self.w && self.y < o.y + o.h && o.y < self.y + self.h
    }
    /// Whether `self` lies wholly inside `o`.
    pub fn inside(&self, o: &LabelBox) -> bool {
        self.x >= o.x && self.y >= o.y && self.x + self.w <= o.x + o.w && self.y + self.h <= o.y + o.h
    }
}

/// Greedy label placement (the usual first-fit scheme of point labelling): labels are
/// taken in priority order (`anchors[0]` first) and each gets the first of eight candidate
/// positions around its anchor — above right, above left, below right, below left, right,
/// left, above, below, each `gap` px clear of the anchor — whose box lies inside `area` and
/// intersects neither a label placed before nor an `obstacle` (markers, legend). A label
/// with no free position is dropped, as is every label after `max` have been placed.
/// Returns one entry per anchor; the placed boxes never intersect each other.
pub fn place_labels(anchors: &[(i32, i32)], sizes: &[(i32, i32)], gap: i32, area: LabelBox, obstacles: &[LabelBox], max: usize) -> Vec<Option<LabelBox>> {
    let mut placed: Vec<LabelBox> = vec![];
    let mut out = vec![None; anchors.len()];
    for (i, (&(ax, ay), &(w, h))) in anchors.iter().zip(sizes).enumerate() {
        if placed.len() >= max {
            break;
        }
        let tries = [
            (ax + gap, ay - gap - h),
            (ax - gap - w, ay - gap - h),
            (ax + gap, ay + gap),
            (ax - gap - w, ay + gap),
            (ax + gap, ay - h / 2),
            (ax - gap - w, ay - h / 2),
            (ax - w / 2, ay - gap - h),
            (ax - w / 2, ay + gap),
        ];
        let free = tries
            .into_iter()
            .map(|(x, y)| LabelBox { x, y, w, h })
            .find(|b| b.inside(&area) && !placed.iter().chain(obstacles).any(|o| o.intersects(b)));
        if let Some(b) = free {
            placed.push(b);
            out[i] = Some(b);
        }
    }
    out
}

/// Order in which the points of a Pareto front get labels: the two ends (largest saving,
/// thickest film) first, then the rest by saving, largest first — so that, when space runs
/// out, the labels that survive span the front instead of crowding its best end.
fn label_priority(front: &[usize], pts: &[(f64, f64)]) -> Vec<usize> {
    let mut by_saving = front.to_vec();
    by_saving.sort_by(|&a, &b| pts[b].1.total_cmp(&pts[a].1).then(pts[b].0.total_cmp(&pts[a].0)));
    let mut out: Vec<usize> = vec![];
    let thickest = front.iter().copied().max_by(|&a, &b| pts[a].0.total_cmp(&pts[b].0));
    for i in by_saving.first().copied().into_iter().chain(thickest).chain(by_saving.iter().copied()) {
        if !out.contains(&i) {
            out.push(i);
        }
    }
    out
}

/// Indices of the Pareto-optimal points (maximising both coordinates), sorted by the first.
fn pareto_front(pts: &[(f64, f64)]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..pts.len()).filter(|&i| pts[i].0.is_finite() && pts[i].1.is_finite()).collect();
    idx.sort_by(|&a, &b| pts[b].0.total_cmp(&pts[a].0).then(pts[b].1.total_cmp(&pts[a].1)));
    let mut front = vec![];
    let mut best = f64::NEG_INFINITY;
    for i in idx {
        if pts[i].1 > best {
            best = pts[i].1;
            front.push(i);
        }
    }
    front.reverse();
    front
}

fn draw_sweep<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, s: &Sweep, sz: Sizes) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let halves = area.split_evenly((1, 2));
    let rad = (sz.line * 2 + 1) as i32;
    // Left: power saving against the design parameter.
    {
        let (x0, x1) = padded_range(s.points.iter().map(|p| p.x), false);
        let (y0, y1) = padded_range(s.points.iter().map(|p| p.saving_w), true);
        let (xt, yt) = (nice_ticks(x0, x1, 6), nice_ticks(y0, y1, 6));
        let mut chart = ChartBuilder::on(&halves[0])
            .margin(12)
            .x_label_area_size(sz.label * 2.8)
            .y_label_area_size(sz.label * 4.6)
            .build_cartesian_2d((x0..x1).ticked(xt.clone()), (y0..y1).ticked(yt.clone()))
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc(s.x_label.as_str())
            .y_desc("power saving, W")
            .label_style((FONT, sz.tick))
            .axis_desc_style((FONT, sz.label))
            .bold_line_style(BLACK.mix(0.12))
            .x_label_formatter(&|v| tick_label(*v, &xt))
            .y_label_formatter(&|v| tick_label(*v, &yt))
            .draw()
            .map_err(de)?;
        for (g, name) in s.groups.iter().enumerate() {
            let c = color(g);
            let pts: Vec<(f64, f64)> = s.points.iter().filter(|p| p.group == g && p.x.is_finite() && p.saving_w.is_finite()).map(|p| (p.x, p.saving_w)).collect();
            let series = chart.draw_series(pts.into_iter().map(|p| Circle::new(p, rad, c.filled()))).map_err(de)?;
            if s.groups.len() > 1 || !name.is_empty() {
                series.label(name.as_str()).legend(move |(x, y)| Circle::new((x + 10, y), rad, c.filled()));
            }
        }
        if s.groups.len() > 1 || s.groups.first().is_some_and(|g| !g.is_empty()) {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK.mix(0.5))
                .label_font((FONT, sz.legend))
                .draw()
                .map_err(de)?;
        }
    }
    // Right: Pareto front of power saving against the lowest h_min.
    {
        let (x0, x1) = padded_range(s.points.iter().map(|p| p.h_min_um), false);
        let (y0, y1) = padded_range(s.points.iter().map(|p| p.saving_w), true);
        let (xt, yt) = (nice_ticks(x0, x1, 6), nice_ticks(y0, y1, 6));
        let mut chart = ChartBuilder::on(&halves[1])
            .margin(12)
            .margin_right(25)
            .x_label_area_size(sz.label * 2.8)
            .y_label_area_size(sz.label * 4.6)
            .build_cartesian_2d((x0..x1).ticked(xt.clone()), (y0..y1).ticked(yt.clone()))
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc("lowest h_min over the cycle, µm")
            .y_desc("power saving, W")
            .label_style((FONT, sz.tick))
            .axis_desc_style((FONT, sz.label))
            .bold_line_style(BLACK.mix(0.12))
            .x_label_formatter(&|v| tick_label(*v, &xt))
            .y_label_formatter(&|v| tick_label(*v, &yt))
            .draw()
            .map_err(de)?;
        let all: Vec<(f64, f64)> = s.points.iter().map(|p| (p.h_min_um, p.saving_w)).collect();
        let grey = RGBColor(150, 150, 150);
        chart
            .draw_series(all.iter().filter(|p| p.0.is_finite() && p.1.is_finite()).map(|&p| Circle::new(p, rad, grey.filled())))
            .map_err(de)?
            .label("candidate")
            .legend(move |(x, y)| Circle::new((x + 10, y), rad, grey.filled()));
        let front = pareto_front(&all);
        let red = color(1);
        let lw = sz.line;
        chart
            .draw_series(LineSeries::new(front.iter().map(|&i| all[i]), red.stroke_width(sz.line)))
            .map_err(de)?
            .label("Pareto front")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], red.stroke_width(lw + 1)));
        chart.draw_series(front.iter().map(|&i| Circle::new(all[i], rad + 1, red.filled()))).map_err(de)?;
        // Labels: front points in priority order, placed greedily so that no two overlap
        // and none covers a front marker; at most `n_labelled` (the rest: `oilfilm rank`).
        let order = label_priority(&front, &all);
        let font = (FONT, sz.small).into_font().color(&BLACK);
        let texts: Vec<String> = order.iter().map(|&i| s.points[i].label.clone()).collect();
        let sizes: Vec<(i32, i32)> = texts
            .iter()
            .map(|t| {
                let (w, h) = area.estimate_text_size(t, &font).unwrap_or(((t.chars().count() as f64 * sz.small * 0.62) as u32, sz.small as u32));
                (w as i32 + 2, h as i32 + 2)
            })
            .collect();
        let anchors: Vec<(i32, i32)> = order.iter().map(|&i| chart.backend_coord(&all[i])).collect();
        let (xr, yr) = chart.plotting_area().get_pixel_range();
        let plot_box = LabelBox { x: xr.start, y: yr.start, w: xr.end - xr.start, h: yr.end - yr.start };
        let r = rad + 1;
        let markers: Vec<LabelBox> = front.iter().map(|&i| chart.backend_coord(&all[i])).map(|(x, y)| LabelBox { x: x - r, y: y - r, w: 2 * r + 1, h: 2 * r + 1 }).collect();
        // The legend sits in the lower left corner: keep labels out of its estimated box.
        let legend_w = ["candidate", "Pareto front"].iter().map(|t| area.estimate_text_size(t, &TextStyle::from((FONT, sz.legend).into_font())).map(|s| s.0).unwrap_or(100) as i32).max().unwrap_or(100) + 50;
        let legend_h = (2.0 * sz.legend * 1.6) as i32 + 20;
        let legend = LabelBox { x: plot_box.x, y: plot_box.y + plot_box.h - legend_h, w: legend_w, h: legend_h };
        let mut obstacles = markers;
        obstacles.push(legend);
        let boxes = place_labels(&anchors, &sizes, rad + 3, plot_box, &obstacles, s.n_labelled);
        for ((&i, text), b) in order.iter().zip(texts).zip(boxes) {
            let Some(b) = b else { continue };
            let (ax, ay) = chart.backend_coord(&all[i]);
            chart.draw_series(std::iter::once(EmptyElement::at(all[i]) + Text::new(text, (b.x - ax + 1, b.y - ay + 1), font.clone()))).map_err(de)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.5))
            .label_font((FONT, sz.legend))
            .draw()
            .map_err(de)?;
    }
    Ok(())
}

/// Writes a figure to `out` (.png or .svg) at `w`×`h` pixels.
fn save(fig: &Figure, out: &Path, w: u32, h: u32) -> Result<(), PlotError> {
    if !(100..=10_000).contains(&w) || !(100..=10_000).contains(&h) {
        return Err(PlotError::BadRequest(format!("image size {w}x{h} is out of range: 100 ≤ width, height ≤ 10000 px")));
    }
    register_font();
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|source| PlotError::Io { path: parent.to_path_buf(), source })?;
    }
    let draw_err = |message: String| PlotError::Draw { path: out.to_path_buf(), message };
    match out.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).as_deref() {
        Some("png") => {
            let root = BitMapBackend::new(out, (w, h)).into_drawing_area();
            draw_figure(&root, fig).map_err(draw_err)
        }
        Some("svg") => {
            let root = SVGBackend::new(out, (w, h)).into_drawing_area();
            draw_figure(&root, fig).map_err(draw_err)
        }
        _ => Err(PlotError::BadRequest(format!("{}: unsupported output format (use a .png or .svg file name)", out.display()))),
    }
}

// ---------------------------------------------------------------------------------------
// Tables.

fn has(df: &DataFrame, name: &str) -> bool {
    df.get_column_names().iter().any(|c| c.as_str() == name)
}

fn column_names(df: &DataFrame) -> Vec<String> {
    df.get_column_names().iter().map(|c| c.to_string()).collect()
}

fn f64_col(df: &DataFrame, table: &str, name: &str) -> Result<Vec<f64>, PlotError> {
    let err = |message: String| PlotError::Column { table: table.to_string(), column: name.to_string(), message };
    let c = df.column(name).map_err(|e| err(e.to_string()))?;
    let c = c.cast(&DataType::Float64).map_err(|e| err(format!("not numeric ({e})")))?;
    let ca = c.f64().map_err(|e| err(e.to_string()))?;
    Ok(ca.iter().map(|v| v.unwrap_or(f64::NAN)).collect())
}

fn str_col(df: &DataFrame, table: &str, name: &str) -> Result<Vec<String>, PlotError> {
    let err = |message: String| PlotError::Column { table: table.to_string(), column: name.to_string(), message };
    let c = df.column(name).map_err(|e| err(e.to_string()))?;
    let c = c.cast(&DataType::String).map_err(|e| err(e.to_string()))?;
    let ca = c.str().map_err(|e| err(e.to_string()))?;
    Ok(ca.iter().map(|v| v.unwrap_or("").to_string()).collect())
}

fn require(df: &DataFrame, table: &str, kind: &str, cols: &[&str], hint: &str) -> Result<(), PlotError> {
    let missing: Vec<&str> = cols.iter().copied().filter(|c| !has(df, c)).collect();
    if missing.is_empty() {
        Ok(())
    } else {
        Err(PlotError::MissingColumns { kind: kind.to_string(), table: table.to_string(), missing: missing.join(", "), hint: hint.to_string() })
    }
}

/// One candidate of the summary table.
#[derive(Debug, Clone)]
pub struct Candidate {
    pub id: i64,
    pub label: String,
    pub ok: bool,
    pub error: String,
    pub h_min_um: f64,
    pub power_saving_w: Option<f64>,
    pub layout: Option<String>,
    pub p_max_crank_deg: f64,
}

fn candidates(summary: &DataFrame) -> Result<Vec<Candidate>, PlotError> {
    const T: &str = "summary.parquet";
    require(summary, T, "any", &["candidate_id"], "")?;
    let n = summary.height();
    let ids = f64_col(summary, T, "candidate_id")?;
    let get_s = |c: &str| -> Result<Vec<String>, PlotError> { if has(summary, c) { str_col(summary, T, c) } else { Ok(vec![String::new(); n]) } };
    let get_f = |c: &str| -> Result<Vec<f64>, PlotError> { if has(summary, c) { f64_col(summary, T, c) } else { Ok(vec![f64::NAN; n]) } };
    let (labels, status, errors, layouts) = (get_s("label")?, get_s("status")?, get_s("error")?, get_s("layout")?);
    let (hmin, pdeg) = (get_f("h_min_um")?, get_f("p_max_crank_deg")?);
    let saving = if has(summary, "power_saving_w") { Some(f64_col(summary, T, "power_saving_w")?) } else { None };
    Ok((0..n)
        .map(|i| Candidate {
            id: ids[i] as i64,
            label: if labels[i].is_empty() { format!("candidate {}", ids[i] as i64) } else { labels[i].clone() },
            ok: status[i].is_empty() || status[i] == "ok",
            error: errors[i].clone(),
            h_min_um: hmin[i],
            power_saving_w: saving.as_ref().map(|s| s[i]),
            layout: has(summary, "layout").then(|| layouts[i].clone()),
            p_max_crank_deg: pdeg[i],
        })
        .collect())
}

/// Candidates best first: by power saving when the summary has it, else by h_min (the
/// thicker the lowest film, the better); failed candidates last.
pub fn ranked(cands: &[Candidate]) -> Vec<Candidate> {
    let key = |c: &Candidate| {
        let v = c.power_saving_w.unwrap_or(c.h_min_um);
        if c.ok && v.is_finite() { v } else { f64::NEG_INFINITY }
    };
    let mut v = cands.to_vec();
    v.sort_by(|a, b| key(b).total_cmp(&key(a)).then(a.id.cmp(&b.id)));
    v
}

const MAX_DEFAULT: usize = 8;

fn select(cands: &[Candidate], requested: &[i64]) -> Result<Vec<Candidate>, PlotError> {
    if requested.is_empty() {
        let ok: Vec<Candidate> = cands.iter().filter(|c| c.ok).cloned().collect();
        if ok.is_empty() {
            return Err(PlotError::BadRequest("no candidate of this run succeeded: nothing to plot (see the error column of summary.parquet)".into()));
        }
        if ok.len() <= MAX_DEFAULT {
            return Ok(ok);
        }
        let mut best = ranked(&ok);
        best.truncate(6);
        return Ok(best);
    }
    let mut out = vec![];
    for &id in requested {
        let Some(c) = cands.iter().find(|c| c.id == id) else {
            let mut ids: Vec<i64> = cands.iter().map(|c| c.id).collect();
            ids.sort_unstable();
            let available = if ids.len() > 20 { format!("{}..{} ({} candidates)", ids[0], ids[ids.len() - 1], ids.len()) } else { ids.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(", ") };
            return Err(PlotError::UnknownCandidate { id, table: "summary.parquet".into(), available });
        };
        if !c.ok {
            return Err(PlotError::CandidateFailed { id, label: c.label.clone(), error: c.error.clone() });
        }
        if !out.iter().any(|o: &Candidate| o.id == id) {
            out.push(c.clone());
        }
    }
    Ok(out)
}

/// A candidate's time series, sorted by crank angle.
#[derive(Debug, Clone)]
struct Trace {
    cand: Candidate,
    crank: Vec<f64>,
    cols: BTreeMap<String, Vec<f64>>,
}

impl Trace {
    fn col(&self, name: &str) -> &[f64] {
        self.cols.get(name).map(|v| v.as_slice()).unwrap_or(&[])
    }
    fn line(&self, name: &str, color: usize, label: String, scale: f64) -> Line {
        Line { name: label, color, points: self.crank.iter().zip(self.col(name)).map(|(&x, &y)| (x, y * scale)).collect(), dashed: false }
    }
}

/// The open results directory.
pub struct Results {
    pub dir: PathBuf,
    pub summary: DataFrame,
    pub candidates: Vec<Candidate>,
    timeseries: Option<DataFrame>,
}

impl Results {
    pub fn open(dir: &Path) -> Result<Results, PlotError> {
        let p = dir.join("summary.parquet");
        if !p.is_file() {
            return Err(PlotError::MissingFile { path: p, hint: "is this an `oilfilm run` output directory?".into() });
        }
        let summary = read_parquet(&p)?;
        let candidates = candidates(&summary)?;
        Ok(Results { dir: dir.to_path_buf(), summary, candidates, timeseries: None })
    }

    fn timeseries(&mut self) -> Result<&DataFrame, PlotError> {
        if self.timeseries.is_none() {
            let p = self.dir.join("timeseries.parquet");
            if !p.is_file() {
                return Err(PlotError::MissingFile { path: p, hint: "time series were not saved for this run (study setting output.timeseries)".into() });
            }
            self.timeseries = Some(read_parquet(&p)?);
        }
        Ok(self.timeseries.as_ref().expect("just loaded"))
    }

    /// The time series of `cands` with the given columns.
    fn traces(&mut self, cands: &[Candidate], kind: PlotKind, cols: &[&str]) -> Result<Vec<Trace>, PlotError> {
        const T: &str = "timeseries.parquet";
        let ts = self.timeseries()?;
        let mut need = vec!["candidate_id", "crank_deg"];
        need.extend_from_slice(cols);
        require(ts, T, kind.name(), &need, "")?;
        let ids = f64_col(ts, T, "candidate_id")?;
        let crank = f64_col(ts, T, "crank_deg")?;
        let data: Vec<Vec<f64>> = cols.iter().map(|c| f64_col(ts, T, c)).collect::<Result<_, _>>()?;
        let mut out = vec![];
        for c in cands {
            let mut rows: Vec<usize> = (0..ids.len()).filter(|&i| ids[i] as i64 == c.id).collect();
            if rows.is_empty() {
                return Err(PlotError::BadRequest(format!("candidate {} ({}) has no rows in {}", c.id, c.label, self.dir.join(T).display())));
            }
            rows.sort_by(|&a, &b| crank[a].total_cmp(&crank[b]));
            out.push(Trace {
                cand: c.clone(),
                crank: rows.iter().map(|&i| crank[i]).collect(),
                cols: cols.iter().zip(&data).map(|(n, d)| (n.to_string(), rows.iter().map(|&i| d[i]).collect())).collect(),
            });
        }
        Ok(out)
    }

    /// Length of the machine cycle, 360° or 720°, from the crank angles written.
    fn cycle_deg(&mut self) -> Result<f64, PlotError> {
        let ts = self.timeseries()?;
        let c = f64_col(ts, "timeseries.parquet", "crank_deg")?;
        Ok(if c.iter().any(|&v| v > 360.0 + 1e-6) { 720.0 } else { 360.0 })
    }

    /// Columns of the time series table.
    fn timeseries_columns(&mut self) -> Result<Vec<String>, PlotError> {
        Ok(column_names(self.timeseries()?))
    }

    /// The successful candidates whose time series carry injector signals (a needle lift
    /// in some row), in summary order.
    pub fn injector_candidates(&mut self) -> Result<Vec<Candidate>, PlotError> {
        const T: &str = "timeseries.parquet";
        let ic = injector_columns(&self.timeseries_columns()?)?;
        let ts = self.timeseries()?;
        let ids = f64_col(ts, T, "candidate_id")?;
        let mut with = std::collections::BTreeSet::new();
        for c in &ic.needle {
            for (id, v) in ids.iter().zip(f64_col(ts, T, c)?) {
                if v.is_finite() {
                    with.insert(*id as i64);
                }
            }
        }
        Ok(self.candidates.iter().filter(|c| c.ok && with.contains(&c.id)).cloned().collect())
    }

    /// Orifice row angles of a candidate (summary column `orifice_angles_deg`); empty when
    /// the run did not write it.
    fn orifice_angles(&self, id: i64) -> Vec<f64> {
        const T: &str = "summary.parquet";
        let (Ok(ids), Ok(cells)) = (f64_col(&self.summary, T, "candidate_id"), str_col(&self.summary, T, "orifice_angles_deg")) else { return vec![] };
        ids.iter().position(|&v| v as i64 == id).and_then(|i| parse_angles(&cells[i]).ok()).unwrap_or_default()
    }
}

fn crank_panel(y_label: &str, cycle: f64, lines: Vec<Line>, include_zero: bool) -> Panel {
    Panel { x_label: "crank angle θc, °".into(), y_label: y_label.into(), x_range: (0.0, cycle), x_ticks: crank_ticks(cycle), lines, include_zero }
}

fn numbered(cols: &[String], prefix: &str) -> Vec<String> {
    let mut v: Vec<(usize, String)> = cols.iter().filter_map(|c| c.strip_prefix(prefix).and_then(|n| n.parse::<usize>().ok()).map(|n| (n, c.clone()))).collect();
    v.sort();
    v.into_iter().map(|(_, c)| c).collect()
}

/// The time-series columns of an `injector` plot, one per orifice row where the run wrote
/// them per row (`needle_lift_um_<row>`, as the runner does), else the single column.
struct InjectorColumns {
    needle: Vec<String>,
    piezo: Vec<String>,
    p: Vec<String>,
    q: Vec<String>,
}

fn injector_columns(all: &[String]) -> Result<InjectorColumns, PlotError> {
    let per_row = |stem: &str| {
        let v = numbered(all, &format!("{stem}_"));
        if v.is_empty() && all.iter().any(|c| c == stem) { vec![stem.to_string()] } else { v }
    };
    let ic = InjectorColumns { needle: per_row("needle_lift_um"), piezo: per_row("piezo_disp_um"), p: numbered(all, "p_inj_mpa_"), q: numbered(all, "q_inj_lpm_") };
    let mut missing = vec![];
    for (v, name) in [(&ic.needle, "needle_lift_um"), (&ic.piezo, "piezo_disp_um"), (&ic.p, "p_inj_mpa_<row>")] {
        if v.is_empty() {
            missing.push(name);
        }
    }
    if !missing.is_empty() {
        return Err(PlotError::MissingColumns {
            kind: "injector".into(),
            table: "timeseries.parquet".into(),
            missing: missing.join(", "),
            hint: " (a run without an injector model has no needle or piezo signals: set [hybrid] injector)".into(),
        });
    }
    Ok(ic)
}

/// The study's name as the run stored it, else the directory's name.
fn study_name(dir: &Path) -> String {
    parquet_metadata(&dir.join("summary.parquet"))
        .ok()
        .and_then(|md| md.into_iter().find(|(k, v)| k == "study_name" && !v.is_empty()).map(|(_, v)| v))
        .unwrap_or_else(|| dir.file_name().map(|s| s.to_string_lossy().to_string()).unwrap_or_default())
}

/// Builds the figure of a time-series plot kind for the selected candidates.
fn series_figure(res: &mut Results, kind: PlotKind, sel: &[Candidate]) -> Result<Figure, PlotError> {
    let name = study_name(&res.dir);
    let cycle = res.cycle_deg()?;
    let multi = sel.len() > 1;
    let body = match kind {
        PlotKind::Orbit => {
            let tr = res.traces(sel, kind, &["x_um", "y_um", "h_min_um", "eccentricity_ratio"])?;
            let orbits = tr
                .iter()
                .enumerate()
                .map(|(i, t)| {
                    // c = h_min / (1 − ε); the row of least ε has the smallest grid error.
                    let (e, h) = (t.col("eccentricity_ratio"), t.col("h_min_um"));
                    let c = (0..e.len()).filter(|&k| e[k].is_finite() && h[k].is_finite() && e[k] < 0.99).min_by(|&a, &b| e[a].total_cmp(&e[b])).map(|k| h[k] / (1.0 - e[k])).unwrap_or(f64::NAN);
                    Orbit {
                        name: t.cand.label.clone(),
                        color: i,
                        clearance_um: c,
                        points: t.crank.iter().zip(t.col("x_um").iter().zip(t.col("y_um"))).map(|(&a, (&x, &y))| (a, x, y)).collect(),
                    }
                })
                .collect();
            return Ok(Figure { title: format!("{name}: journal-centre orbit, crank angle marked every 90°"), body: Body::Orbits { orbits, cycle_deg: cycle } });
        }
        PlotKind::Hmin => {
            let tr = res.traces(sel, kind, &["h_min_um"])?;
            let lines = tr.iter().enumerate().map(|(i, t)| t.line("h_min_um", i, t.cand.label.clone(), 1.0)).collect();
            return Ok(Figure { title: format!("{name}: minimum film thickness"), body: Body::Panels(vec![crank_panel("h_min, µm", cycle, lines, true)]) });
        }
        PlotKind::Pmax => {
            let tr = res.traces(sel, kind, &["p_max_mpa"])?;
            let lines = tr.iter().enumerate().map(|(i, t)| t.line("p_max_mpa", i, t.cand.label.clone(), 1.0)).collect();
            return Ok(Figure { title: format!("{name}: peak film pressure"), body: Body::Panels(vec![crank_panel("p_max, MPa", cycle, lines, true)]) });
        }
        PlotKind::Forces => {
            let cols = ["film_force_x_n", "film_force_y_n", "film_force_n"];
            let tr = res.traces(sel, kind, &cols)?;
            let names = ["film force F_x, kN", "film force F_y, kN", "film force |F|, kN"];
            cols.iter()
                .zip(names)
                .map(|(c, n)| crank_panel(n, cycle, tr.iter().enumerate().map(|(i, t)| t.line(c, i, t.cand.label.clone(), 1e-3)).collect(), true))
                .collect()
        }
        PlotKind::Power => {
            let has_inj = res.timeseries_columns()?.iter().any(|c| c == "injection_power_w");
            let cols: &[&str] = if has_inj { &["friction_power_w", "injection_power_w"] } else { &["friction_power_w"] };
            let tr = res.traces(sel, kind, cols)?;
            let mut panels = vec![crank_panel("friction power, W", cycle, tr.iter().enumerate().map(|(i, t)| t.line("friction_power_w", i, t.cand.label.clone(), 1.0)).collect(), true)];
            if has_inj {
                panels.push(crank_panel("injection power, W", cycle, tr.iter().enumerate().map(|(i, t)| t.line("injection_power_w", i, t.cand.label.clone(), 1.0)).collect(), true));
            }
            panels
        }
        PlotKind::Injector => {
            let ic = injector_columns(&res.timeseries_columns()?)?;
            let mut cols: Vec<&str> = vec![];
            for c in ic.needle.iter().chain(&ic.piezo).chain(&ic.p).chain(&ic.q) {
                cols.push(c.as_str());
            }
            let tr = res.traces(sel, kind, &cols)?;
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
                        let mut l = t.line(c, if multi { i } else { r }, label, 1.0);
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
            panels
        }
        PlotKind::Pressure | PlotKind::Sweep => unreachable!("not a time-series plot"),
    };
    let title = match kind {
        PlotKind::Forces => format!("{name}: film force components"),
        PlotKind::Power => format!("{name}: power loss"),
        _ => format!("{name}: injector"),
    };
    Ok(Figure { title, body: Body::Panels(body) })
}

/// Key/value metadata of a Parquet file.
fn parquet_metadata(path: &Path) -> Result<Vec<(String, String)>, PlotError> {
    use polars::prelude::{ParquetReader, SerReader};
    let f = std::fs::File::open(path).map_err(|source| PlotError::Io { path: path.to_path_buf(), source })?;
    let mut r = ParquetReader::new(f);
    let md = r.get_metadata().map_err(|source| ResultsError::Polars { path: path.to_path_buf(), source })?;
    Ok(md.key_value_metadata().iter().flatten().map(|kv| (kv.key.clone(), kv.value.clone().unwrap_or_default())).collect())
}

/// The study that produced `dir`, from the study text the run stored in the summary's
/// metadata; `None` when absent or unreadable (results written by other tools).
fn stored_study(dir: &Path) -> Option<crate::study::Study> {
    let md = parquet_metadata(&dir.join("summary.parquet")).ok()?;
    let (_, text) = md.into_iter().find(|(k, v)| k == "study_toml" && !v.is_empty())?;
    crate::study::Study::from_str_named(&text, "study_toml").ok()
}

/// The orifices of a hybrid design's rows, in the convention of `Study::hybrid_bearing`:
/// each row at bearing angle Θ is a pair of orifices symmetric across the width, at
/// z = āb·L and (1 − āb)·L (āb the land ratio, L the bearing width).
pub fn hybrid_orifice_marks(angles_deg: &[f64], land_ratio: f64, diameter_mm: f64, width_mm: f64) -> Vec<OrificeMark> {
    angles_deg
        .iter()
        .flat_map(|&a| [land_ratio, 1.0 - land_ratio].map(|zr| OrificeMark { theta_deg: a, z_mm: zr * width_mm, diameter_mm }))
        .collect()
}

/// Orifice row angles of a summary's `orifice_angles_deg` cell ("180;225"; empty: none).
fn parse_angles(cell: &str) -> Result<Vec<f64>, String> {
    cell.split(';').map(str::trim).filter(|t| !t.is_empty()).map(|t| t.parse::<f64>().map_err(|_| format!("'{t}' in '{cell}' is not an angle"))).collect()
}

/// Orifices of one candidate: the study's fixed `bearing.orifices` plus, for a hybrid
/// design, its rows from the summary (`orifice_angles_deg`, `land_ratio`,
/// `orifice_diameter_mm`, falling back to the study's `[hybrid]` values). `width_mm`
/// stands in for the bearing width when the study text is not stored.
fn orifice_marks(summary: &DataFrame, study: Option<&crate::study::Study>, id: i64, width_mm: Option<f64>) -> Result<Vec<OrificeMark>, PlotError> {
    const T: &str = "summary.parquet";
    let mut out: Vec<OrificeMark> = study
        .map(|s| s.bearing.orifices.iter().map(|o| OrificeMark { theta_deg: o.angle_deg, z_mm: o.z_m * 1e3, diameter_mm: o.diameter_m * 1e3 }).collect())
        .unwrap_or_default();
    if !has(summary, "orifice_angles_deg") {
        return Ok(out);
    }
    let ids = f64_col(summary, T, "candidate_id")?;
    let Some(i) = ids.iter().position(|&v| v as i64 == id) else {
        return Err(PlotError::UnknownCandidate { id, table: T.into(), available: ids.iter().map(|v| (*v as i64).to_string()).collect::<Vec<_>>().join(", ") });
    };
    let cells = str_col(summary, T, "orifice_angles_deg")?;
    let angles = parse_angles(&cells[i]).map_err(|message| PlotError::Column { table: T.into(), column: "orifice_angles_deg".into(), message })?;
    if angles.is_empty() {
        return Ok(out);
    }
    let hybrid = study.and_then(|s| s.hybrid.as_ref());
    let value = |col: &str, fallback: Option<f64>| -> Result<f64, PlotError> {
        let v = if has(summary, col) { f64_col(summary, T, col)?[i] } else { f64::NAN };
        v.is_finite().then_some(v).or(fallback).ok_or_else(|| PlotError::MissingColumns {
            kind: "pressure".into(),
            table: T.into(),
            missing: col.into(),
            hint: " (needed to place the orifices of a hybrid design)".into(),
        })
    };
    let land = value("land_ratio", hybrid.map(|h| h.land_ratio))?;
    let diameter_mm = value("orifice_diameter_mm", hybrid.map(|h| h.orifice_diameter_m * 1e3))?;
    let Some(width_mm) = study.map(|s| s.bearing.width_m * 1e3).or(width_mm) else {
        return Err(PlotError::BadRequest(format!("candidate {id}: the bearing width is unknown (no study text in {T}'s metadata), so its orifices cannot be placed")));
    };
    out.extend(hybrid_orifice_marks(&angles, land, diameter_mm, width_mm));
    Ok(out)
}

/// The orifices a `pressure` map of candidate `id` draws: the study's `bearing.orifices`
/// and, for a hybrid design, the pair of orifices of each of its rows (see
/// [`hybrid_orifice_marks`]).
pub fn candidate_orifices(dir: &Path, id: i64) -> Result<Vec<OrificeMark>, PlotError> {
    let res = Results::open(dir)?;
    orifice_marks(&res.summary, stored_study(dir).as_ref(), id, None)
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

fn pressure_figure(res: &mut Results, req: &PlotRequest) -> Result<Figure, PlotError> {
    const T: &str = "fields.parquet";
    let path = res.dir.join(T);
    if !path.is_file() {
        return Err(PlotError::NoFields { path });
    }
    let sel = select(&res.candidates, &req.candidates)?;
    if sel.len() > 1 && !req.candidates.is_empty() {
        return Err(PlotError::BadRequest("plot 'pressure' shows one candidate: give one --candidate".into()));
    }
    let cand = sel[0].clone();
    let df = read_parquet(&path)?;
    require(&df, T, "pressure", &["candidate_id", "crank_deg", "theta_deg", "z_mm", "p_mpa"], "")?;
    let ids = f64_col(&df, T, "candidate_id")?;
    let crank = f64_col(&df, T, "crank_deg")?;
    let rows: Vec<usize> = (0..ids.len()).filter(|&i| ids[i] as i64 == cand.id).collect();
    if rows.is_empty() {
        return Err(PlotError::BadRequest(format!("candidate {} ({}) has no pressure field in {}", cand.id, cand.label, path.display())));
    }
    let want = req.crank_deg.or(Some(cand.p_max_crank_deg).filter(|v| v.is_finite())).unwrap_or(crank[rows[0]]);
    let at = rows.iter().map(|&i| crank[i]).min_by(|a, b| (a - want).abs().total_cmp(&(b - want).abs())).expect("rows is not empty");
    let rows: Vec<usize> = rows.into_iter().filter(|&i| crank[i] == at).collect();
    let (theta, z, p) = (f64_col(&df, T, "theta_deg")?, f64_col(&df, T, "z_mm")?, f64_col(&df, T, "p_mpa")?);
    let pick = |v: &[f64]| rows.iter().map(|&i| v[i]).collect::<Vec<f64>>();
    let (t, zz, f) = field_from_rows(&pick(&theta), &pick(&z), &pick(&p))?;
    let title = format!("{}: film pressure, {} at θc = {:.1}°", study_name(&res.dir), cand.label, at);
    // Without a stored study the field's axial extent is the bearing width (z₀ = 0, z_n = L).
    let width_mm = zz.last().copied().zip(zz.first().copied()).map(|(b, a)| b - a);
    let orifices = orifice_marks(&res.summary, stored_study(&res.dir).as_ref(), cand.id, width_mm)?;
    field_figure(&t, &zz, &f, &orifices, title)
}

fn field_figure(theta_deg: &[f64], z_mm: &[f64], p_mpa: &[f64], orifices: &[OrificeMark], title: String) -> Result<Figure, PlotError> {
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
    Ok(Figure { title, body: Body::Field(Field { theta_deg: theta_deg.to_vec(), z_mm: z_mm.to_vec(), p_mpa: p_mpa.to_vec(), orifices: orifices.to_vec() }) })
}

/// Renders a film pressure map over the unwrapped bearing surface: `p_mpa` is row-major,
/// `p_mpa[k * theta_deg.len() + j]` at (Θ_j, z_k); orifices are drawn as rings.
pub fn render_pressure_field(
    theta_deg: &[f64],
    z_mm: &[f64],
    p_mpa: &[f64],
    orifices: &[OrificeMark],
    title: &str,
    out: &Path,
    width: u32,
    height: u32,
) -> Result<(), PlotError> {
    save(&field_figure(theta_deg, z_mm, p_mpa, orifices, title.to_string())?, out, width, height)
}

/// Numeric summary columns a sweep can put on its x axis (design parameters and results).
fn numeric_columns(df: &DataFrame) -> Vec<String> {
    df.columns().iter().filter(|c| c.dtype().is_primitive_numeric()).map(|c| c.name().to_string()).collect()
}

/// Most labels on a sweep's Pareto front: 10 names fit beside the markers at the default
/// 1200×800 px without crowding; the ranked list is `oilfilm rank`'s job.
const SWEEP_LABELS: usize = 10;

fn sweep_figure(summary: &DataFrame, x: Option<&str>, title: String) -> Result<Figure, PlotError> {
    const T: &str = "summary.parquet";
    require(summary, T, "sweep", &["power_saving_w", "h_min_um"], " (power savings come from a design sweep against the conventional bearing)")?;
    let cols = numeric_columns(summary);
    let Some(x) = x else {
        return Err(PlotError::BadRequest(format!("plot 'sweep' needs --x <column>: one of {}", cols.join(", "))));
    };
    if !has(summary, x) {
        return Err(PlotError::MissingColumns { kind: "sweep".into(), table: T.into(), missing: x.into(), hint: format!(" (numeric columns: {})", cols.join(", ")) });
    }
    if !cols.iter().any(|c| c == x) {
        return Err(PlotError::BadRequest(format!("--x {x}: column is not numeric; numeric columns: {}", cols.join(", "))));
    }
    let cands = candidates(summary)?;
    let xs = f64_col(summary, T, x)?;
    let (h, s) = (f64_col(summary, T, "h_min_um")?, f64_col(summary, T, "power_saving_w")?);
    let mut groups: Vec<String> = vec![];
    let mut points = vec![];
    for (i, c) in cands.iter().enumerate() {
        if !c.ok {
            continue;
        }
        let g = c.layout.clone().unwrap_or_default();
        let gi = groups.iter().position(|x| *x == g).unwrap_or_else(|| {
            groups.push(g.clone());
            groups.len() - 1
        });
        points.push(SweepPoint { x: xs[i], h_min_um: h[i], saving_w: s[i], label: format!("#{} {}", c.id, c.label), group: gi });
    }
    if points.is_empty() {
        return Err(PlotError::BadRequest("plot 'sweep': no candidate succeeded".into()));
    }
    let x_label = axis_label(x);
    Ok(Figure { title, body: Body::Sweep(Sweep { x_label, groups, points, n_labelled: SWEEP_LABELS }) })
}

/// A readable axis label for a column name (`speed_rpm` → "speed, rpm").
fn axis_label(col: &str) -> String {
    const UNITS: [(&str, &str); 13] = [
        ("_mm_s", "mm/s"),
        ("_um", "µm"),
        ("_mm", "mm"),
        ("_m", "m"),
        ("_deg", "°"),
        ("_rpm", "rpm"),
        ("_mpa", "MPa"),
        ("_pa", "Pa"),
        ("_w", "W"),
        ("_n", "N"),
        ("_pct", "%"),
        ("_lpm", "l/min"),
        ("_s", "s"),
    ];
    for (suf, unit) in UNITS {
        if let Some(stem) = col.strip_suffix(suf) {
            return format!("{}, {unit}", stem.replace('_', " "));
        }
    }
    col.replace('_', " ")
}

/// Renders the sweep figure (power saving against `x`, Pareto front against h_min) of a
/// summary table.
pub fn render_sweep(summary: &DataFrame, x: &str, title: &str, out: &Path, width: u32, height: u32) -> Result<(), PlotError> {
    save(&sweep_figure(summary, Some(x), title.to_string())?, out, width, height)
}

/// Draws one plot of a results directory; returns the file written.
pub fn plot(dir: &Path, req: &PlotRequest) -> Result<PathBuf, PlotError> {
    let mut res = Results::open(dir)?;
    plot_with(&mut res, req)
}

fn plot_with(res: &mut Results, req: &PlotRequest) -> Result<PathBuf, PlotError> {
    let out = req.out.clone().unwrap_or_else(|| res.dir.join(format!("{}.png", req.kind.name())));
    let fig = match req.kind {
        PlotKind::Pressure => pressure_figure(res, req)?,
        PlotKind::Sweep => {
            if !req.candidates.is_empty() {
                return Err(PlotError::BadRequest("plot 'sweep' shows every candidate: --candidate does not apply".into()));
            }
            sweep_figure(&res.summary, req.x.as_deref(), format!("{}: power saving of the design sweep", study_name(&res.dir)))?
        }
        PlotKind::Injector if req.candidates.is_empty() => {
            // Default: the candidates that ran an injector (the best few when many).
            let with = res.injector_candidates()?;
            if with.is_empty() {
                let ok: Vec<String> = res.candidates.iter().filter(|c| c.ok).map(|c| format!("{} ({})", c.id, c.label)).collect();
                return Err(PlotError::NoInjectorSignals { candidates: ok.join(", "), with_signals: "none".into() });
            }
            let sel = select(&with, &[])?;
            series_figure(res, PlotKind::Injector, &sel)?
        }
        k => {
            let sel = select(&res.candidates, &req.candidates)?;
            series_figure(res, k, &sel)?
        }
    };
    save(&fig, &out, req.width, req.height)?;
    Ok(out)
}

// ---------------------------------------------------------------------------------------
// Report.

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn cell(df: &DataFrame, col: &str, i: usize) -> String {
    let Ok(c) = df.column(col) else { return String::new() };
    if c.dtype().is_float() {
        let v = f64_col(df, "", col).ok().and_then(|v| v.get(i).copied()).unwrap_or(f64::NAN);
        if !v.is_finite() {
            return "–".into();
        }
        let a = v.abs();
        return if a >= 1000.0 { format!("{v:.0}") } else if a >= 10.0 { format!("{v:.1}") } else if a >= 0.1 || a == 0.0 { format!("{v:.3}") } else { format!("{v:.3e}") };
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
            "candidate_id", "speed_rpm", "h_min_um", "h_min_crank_deg", "p_max_mpa", "p_max_crank_deg", "film_force_max_n", "friction_power_w",
            "vrms_mm_s", "cycles", "film_solves", "wall_s", "power_saving_w", "power_saving_pct", "rank", "injection_power_w", "status", "error", "label", "layout",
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
        "candidate_id", "label", "layout", "rule", "speed_rpm", "status", "h_min_um", "h_min_crank_deg", "p_max_mpa", "friction_power_w", "injection_power_w",
        "power_saving_w", "power_saving_pct", "vrms_mm_s",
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
        let _ = write!(html, "<p>Plotted (highlighted): {}{}.</p>\n", shown.iter().map(|c| format!("#{} {}", c.id, html_escape(&c.label))).collect::<Vec<_>>().join("; "), if baseline.is_empty() { "" } else { " — including the conventional baseline" });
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
    fn nice_ticks_cover_range() {
        assert_eq!(nice_ticks(0.0, 10.0, 5), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        let t = nice_ticks(-33.6, 33.6, 8);
        assert!(t.contains(&0.0) && t.len() >= 5, "{t:?}");
        assert_eq!(tick_label(2.5, &[0.0, 2.5, 5.0]), "2.5");
        assert_eq!(tick_label(90.0, &crank_ticks(720.0)), "90");
        assert_eq!(tick_label(0.2, &[0.0, 0.2, 0.4]), "0.2");
    }

    #[test]
    fn pareto_front_keeps_non_dominated_points() {
        let pts = [(1.0, 5.0), (2.0, 4.0), (1.5, 3.0), (3.0, 1.0), (0.5, 5.5), (2.5, 0.5)];
        let f = pareto_front(&pts);
        assert_eq!(f, vec![4, 0, 1, 3]);
    }

    #[test]
    fn orbit_interpolates_cyclically() {
        let pts = vec![(10.0, 1.0, 0.0), (350.0, 0.0, 1.0)];
        let p = orbit_at(&pts, 0.0, 360.0).unwrap();
        assert!((p.0 - 0.5).abs() < 1e-12 && (p.1 - 0.5).abs() < 1e-12, "{p:?}");
    }

    #[test]
    fn axis_labels_carry_units() {
        assert_eq!(axis_label("speed_rpm"), "speed, rpm");
        assert_eq!(axis_label("orifice_angle_deg"), "orifice angle, °");
        assert_eq!(axis_label("rule"), "rule");
    }
}
