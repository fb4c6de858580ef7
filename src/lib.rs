//! oilfilm — hybrid (actively lubricated) journal bearings of reciprocating machines.
//!
//! Physics follows Estupiñán's thesis (DTU, 2009): the Reynolds equation modified for
//! radial oil injection (Eq. 4.1, 4.4), a slider-crank multibody model (Ch. 2, App. A),
//! injection rules and injector dynamics (Ch. 4.2), coupled and time-stepped (Ch. 5).
//!
//! Sign conventions used throughout the crate: the inertial frame (X, Y) sits at the
//! bearing centre, X along the cylinder axis; bearing angle Θ is measured from +X
//! towards +Y, which is also the positive sense of crank/journal rotation (θc, Ω).

#![warn(missing_docs)]
// `!(x > 0.0)` is how this crate rejects NaN together with out-of-range values; the
// `partial_cmp` form clippy suggests hides exactly that.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Solver kernels and figure builders take their arrays and sizes explicitly.
#![allow(clippy::too_many_arguments)]
// Rows of (angle, nodes, values) tuples are the natural types of a few internal tables.
#![allow(clippy::type_complexity)]

// Physics, bottom up: geometry and grid → the modified Reynolds equation → film results →
// solver backends (LU, SOR, GPU) → closed forms and static points; the machine (mechanism,
// loads, injection rules, injectors, rotor) → the coupled cycle (case II) and the flexible
// crankshaft (case III).
pub mod backend;
pub mod bearing;
pub mod cavitation;
pub mod closed_form;
pub mod cycle;
pub mod expr;
pub mod film;
pub mod flexible;
pub mod grid;
pub mod injection;
pub mod injector;
pub mod loads;
pub mod mechanism;
pub mod reynolds;
pub mod rotor;
pub mod rotordynamic;
pub mod statics;
pub mod supply;

// Data: study files, design spaces, result tables, figures.
pub mod design;
pub mod plot;
pub mod results;
pub mod study;

// The application layer: plans, cases, lockstep, sweeps (see ARCHITECTURE.md).
pub mod run;

pub use backend::{AxialMode, FilmBackend, FilmProblem, SolverKind, SolverParams, WarmStart, make_backend};
pub use bearing::{Bearing, JournalState, Orifice};
pub use cavitation::{Cavitation, ClippedIntegral};
pub use film::FilmResult;
pub use grid::{Grid, GridSpec};
pub use reynolds::{AxialGrooves, CircumferentialBoundary, FilmError, FilmOptions};
