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

pub mod backend;
pub mod bearing;
pub mod cavitation;
pub mod closed_form;
pub mod film;
pub mod grid;
pub mod reynolds;
pub mod statics;

pub use backend::{make_backend, FilmBackend, FilmProblem, SolverKind, SolverParams};
pub use bearing::{Bearing, JournalState, Orifice};
pub use cavitation::Cavitation;
pub use film::FilmResult;
pub use grid::{Grid, GridSpec};
pub use reynolds::{CircumferentialBoundary, FilmError, FilmOptions};
pub mod injection;
pub mod injector;
pub mod loads;
pub mod mechanism;
pub mod cycle;
pub mod flexible;
pub mod design;
pub mod rotor;
pub mod plot;
pub mod results;
pub mod runner;
pub mod scheduler;
pub mod study;
pub mod sweep;
