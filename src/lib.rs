//! oilfilm — hybrid (actively lubricated) journal bearings of reciprocating machines.
//!
//! Physics follows Estupiñán's thesis (DTU, 2009): the Reynolds equation modified for
//! radial oil injection (Eq. 4.1, 4.4), a slider-crank multibody model (Ch. 2, App. A),
//! injection rules and injector dynamics (Ch. 4.2), coupled and time-stepped (Ch. 5).
//!
//! Sign conventions used throughout the crate: the inertial frame (X, Y) sits at the
//! bearing centre, X along the cylinder axis; bearing angle Θ is measured from +X
//! towards +Y, which is also the positive sense of crank/journal rotation (θc, Ω).

pub mod loads;
pub mod mechanism;
