#![doc = include_str!("../README.md")]
#![cfg_attr(not(feature = "std"), no_std)]

pub mod active_set;
#[cfg(feature = "clarabel")]
pub mod clarabel_backend;
pub mod condense;
pub mod coupling_torque;
pub mod error;
pub mod mpc;
pub mod problem;
pub mod qp;
pub mod settings;
pub mod shapes;
#[cfg(test)]
mod testutil;

pub use active_set::ActiveSet;
pub use condense::Condensed;
pub use coupling_torque::{CoupledStep, CouplingTorqueMpc};
pub use error::{MpcError, SolveInfo, SolveStatus};
pub use mpc::{Mpc, Preview, StepResult};
pub use problem::{Limits, LinearModel, Scaling, Weights};
pub use qp::{DenseQp, KktResiduals, QpSolver};
pub use settings::{ActiveSetSettings, MpcSettings};
pub use shapes::{AnkleMpc, GrubMpc, JointMpc, TinyBenchMpc};
