//! softctl-mpc: condensed linear MPC with an exact, allocation-free QP solver.
#![cfg_attr(not(feature = "std"), no_std)]

pub mod active_set;
pub mod error;
pub mod qp;
pub mod settings;

pub use active_set::ActiveSet;
pub use error::{MpcError, SolveInfo, SolveStatus};
pub use qp::{DenseQp, KktResiduals, QpSolver};
pub use settings::{ActiveSetSettings, MpcSettings};
