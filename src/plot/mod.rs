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
//!
//! One concept per file: the figure model, drawing primitives and image output in
//! `figure.rs`; a file per figure kind (`series.rs` for the crank-angle series,
//! `injector.rs`, `orbit.rs`, `pressure.rs`, `sweep.rs`); non-overlapping labels and the
//! Pareto front in `labels.rs`; the Parquet access in `data.rs`; the HTML report in
//! `report.rs`. This file holds the request, the errors and the dispatch.

mod data;
mod figure;
mod injector;
mod labels;
mod orbit;
mod pressure;
mod report;
mod series;
mod sweep;

pub use data::{Candidate, OrificeMark, Results, candidate_orifices, hybrid_orifice_marks, ranked};
pub use figure::{OUTLIER_FENCE_IQR, RobustRange, robust_range};
pub use labels::{LabelBox, place_labels};
pub use pressure::render_pressure_field;
pub use report::{REPORT_ZERO, format_number, report};
pub use sweep::{SweepLayout, render_sweep, sweep_layout};

use crate::results::ResultsError;
use data::{select, study_name};
use figure::save;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use thiserror::Error;

/// The message a `pressure` plot gives when the run saved no pressure fields.
pub const NO_FIELDS: &str = "pressure fields were not saved for this run (study setting output.pressure_fields)";

/// Why a plot or report could not be drawn.
#[derive(Debug, Error)]
pub enum PlotError {
    /// Reading a Parquet table failed.
    #[error(transparent)]
    Results(#[from] ResultsError),
    /// A file the plot needs is absent.
    #[error("{path}: not found — {hint}")]
    MissingFile {
        /// The file looked for.
        path: PathBuf,
        /// What its absence likely means.
        hint: String,
    },
    /// A `pressure` plot of a run that saved no pressure fields.
    #[error("{NO_FIELDS}: {path} is absent")]
    NoFields {
        /// The `fields.parquet` looked for.
        path: PathBuf,
    },
    /// A table lacks columns the plot needs.
    #[error("plot '{kind}' needs column(s) {missing} in {table}, which this run did not write{hint}")]
    MissingColumns {
        /// The plot kind.
        kind: String,
        /// The table's file name.
        table: String,
        /// The missing columns, comma-separated.
        missing: String,
        /// Extra advice (empty or starting with a space).
        hint: String,
    },
    /// A candidate id the summary does not have.
    #[error("unknown candidate id {id}: {table} has candidate ids {available}")]
    UnknownCandidate {
        /// The id asked for.
        id: i64,
        /// The table searched.
        table: String,
        /// The ids it has (a range when many).
        available: String,
    },
    /// A candidate that failed, so it has nothing to plot.
    #[error("candidate {id} ({label}) failed, so it has no time series to plot: {error}")]
    CandidateFailed {
        /// The candidate's id.
        id: i64,
        /// Its label.
        label: String,
        /// Why it failed.
        error: String,
    },
    /// An `injector` plot of candidates that ran without an injector model.
    #[error(
        "plot 'injector': candidate(s) {candidates} ran without an injector model (prescribed injection pressures or no orifice rows), so their needle and piezo columns are empty; candidates with injector signals: {with_signals}"
    )]
    NoInjectorSignals {
        /// The candidates asked for, "id (label)", comma-separated.
        candidates: String,
        /// The candidates that do have injector signals ("none" when none).
        with_signals: String,
    },
    /// A request that cannot be drawn (bad size, format or option); the text says why.
    #[error("{0}")]
    BadRequest(String),
    /// A column of the wrong type or with unreadable cells.
    #[error("{table}: column {column}: {message}")]
    Column {
        /// The table's file name.
        table: String,
        /// The column.
        column: String,
        /// What is wrong with it.
        message: String,
    },
    /// Drawing the image failed.
    #[error("drawing {path}: {message}")]
    Draw {
        /// The image being drawn.
        path: PathBuf,
        /// The drawing backend's error.
        message: String,
    },
    /// Creating a directory or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The path written.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// The kinds of plot `oilfilm plot --kind` draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlotKind {
    /// Journal-centre orbits inside the clearance circle (x, y in µm).
    Orbit,
    /// Minimum film thickness (µm) against the crank angle.
    Hmin,
    /// Peak film pressure (MPa) against the crank angle.
    Pmax,
    /// Film force components F_x, F_y and |F| (kN) against the crank angle.
    Forces,
    /// Friction power and, when written, injection power (W) against the crank angle.
    Power,
    /// Needle lift and piezo stroke (µm), injection pressure (MPa) and flow (l/min) per
    /// orifice row against the crank angle.
    Injector,
    /// Film pressure (MPa) over the unwrapped bearing surface (Θ in °, z in mm).
    Pressure,
    /// Power saving (W) of a design sweep against a design parameter and against the
    /// lowest h_min (µm), with its Pareto front.
    Sweep,
}

impl PlotKind {
    /// Every kind, in the order `--kind` lists them.
    pub const ALL: [PlotKind; 8] = [PlotKind::Orbit, PlotKind::Hmin, PlotKind::Pmax, PlotKind::Forces, PlotKind::Power, PlotKind::Injector, PlotKind::Pressure, PlotKind::Sweep];
    /// The kind's name on the command line (`orbit`, `hmin`, …).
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
        PlotKind::ALL.into_iter().find(|k| k.name() == s.to_ascii_lowercase()).ok_or_else(|| format!("unknown plot kind '{s}': one of {}", PlotKind::ALL.map(|k| k.name()).join(", ")))
    }
}

/// What to plot and how big.
#[derive(Debug, Clone)]
pub struct PlotRequest {
    /// The kind of plot.
    pub kind: PlotKind,
    /// Candidate ids; empty: all (the best few when there are many).
    pub candidates: Vec<i64>,
    /// Output file (.png or .svg); `None`: `<dir>/<kind>.png`.
    pub out: Option<PathBuf>,
    /// Image width, px (100 to 10000).
    pub width: u32,
    /// Image height, px (100 to 10000).
    pub height: u32,
    /// `sweep`: the design parameter (summary column) on the x axis.
    pub x: Option<String>,
    /// `pressure`: crank angle of the field, ° (nearest saved one); default: that of p_max.
    pub crank_deg: Option<f64>,
}

impl PlotRequest {
    /// A request for `kind` with the defaults: every candidate, `<dir>/<kind>.png`,
    /// 1200×800 px.
    pub fn new(kind: PlotKind) -> Self {
        PlotRequest { kind, candidates: vec![], out: None, width: 1200, height: 800, x: None, crank_deg: None }
    }
}

/// Draws one plot of a results directory; returns the file written.
pub fn plot(dir: &Path, req: &PlotRequest) -> Result<PathBuf, PlotError> {
    let mut res = Results::open(dir)?;
    plot_with(&mut res, req)
}

/// Draws one plot of an open results directory; returns the file written.
fn plot_with(res: &mut Results, req: &PlotRequest) -> Result<PathBuf, PlotError> {
    let out = req.out.clone().unwrap_or_else(|| res.dir.join(format!("{}.png", req.kind.name())));
    let (w, h) = (req.width, req.height);
    match req.kind {
        PlotKind::Pressure => save(&pressure::pressure_figure(res, req)?, &out, w, h)?,
        PlotKind::Sweep => {
            if !req.candidates.is_empty() {
                return Err(PlotError::BadRequest("plot 'sweep' shows every candidate: --candidate does not apply".into()));
            }
            let fig = sweep::sweep_figure(&res.summary, req.x.as_deref(), format!("{}: power saving of the design sweep", study_name(&res.dir)))?;
            save(&fig, &out, w, h)?
        }
        PlotKind::Injector => {
            let sel = if req.candidates.is_empty() {
                // Default: the candidates that ran an injector (the best few when many).
                let with = res.injector_candidates()?;
                if with.is_empty() {
                    let ok: Vec<String> = res.candidates.iter().filter(|c| c.ok).map(|c| format!("{} ({})", c.id, c.label)).collect();
                    return Err(PlotError::NoInjectorSignals { candidates: ok.join(", "), with_signals: "none".into() });
                }
                select(&with, &[])?
            } else {
                select(&res.candidates, &req.candidates)?
            };
            save(&injector::injector_figure(res, &sel)?, &out, w, h)?
        }
        PlotKind::Orbit => {
            let sel = select(&res.candidates, &req.candidates)?;
            save(&orbit::orbit_figure(res, &sel)?, &out, w, h)?
        }
        k @ (PlotKind::Hmin | PlotKind::Pmax | PlotKind::Forces | PlotKind::Power) => {
            let sel = select(&res.candidates, &req.candidates)?;
            save(&series::series_figure(res, k, &sel)?, &out, w, h)?
        }
    }
    Ok(out)
}
