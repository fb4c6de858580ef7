//! The application layer: everything between a study file and its result tables. The
//! physics below (film, mechanism, cycle, flexible…) knows nothing of it; it imports
//! downwards only (see ARCHITECTURE.md).
//!
//! One study through a run:
//!
//! 1. [`plan`]: [`Plan::from_file`] parses and validates the study (`crate::study`) and
//!    resolves its `[sweep]` (`crate::design`); [`plan::cases`] numbers every case;
//!    [`Shard`] picks a process's share; `oilfilm plan` is [`plan::write_plan`].
//! 2. [`execute`]: [`execute::run_cases`] runs cases, each on its own backend in parallel,
//!    or all in [`lockstep`] on one shared backend.
//! 3. [`case`]: one candidate's coupled cycle — case II or case III — with its film solves
//!    through one film handle (`crate::backend::CaseFilm`), so both join a lockstep batch.
//! 4. [`tables`]: the rows of summary, timeseries and fields tables, and the power-saving
//!    and rank columns derived over a union of rows.
//! 5. [`sweep`]: parts written as candidates finish, resume, shards, merge, and the union
//!    of parts read back ([`sweep::scan_summaries`]).

pub mod case;
pub mod execute;
pub mod lockstep;
pub mod plan;
pub mod sweep;
pub mod tables;

pub use case::{CaseError, CaseOutcome, run_case, run_case_with};
pub use execute::{backend_label, run_all, run_cases, uses_lockstep};
pub use plan::{Case, Plan, Shard, cases};
pub use sweep::{RunOptions, merge, run, scan_summaries};
pub use tables::{Status, add_power_saving, write_results};
