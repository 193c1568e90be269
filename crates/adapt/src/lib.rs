#![doc = include_str!("../README.md")]
// Tests always have the standard library (float methods, printing); the library itself
// is `no_std` without the `std` feature.
#![cfg_attr(not(any(feature = "std", test)), no_std)]

pub mod controller;
pub mod error;
pub mod estimate;
pub mod identify;
pub mod ilc;
pub mod mrac;
pub mod pid;
pub mod pso;
pub mod reference;
pub mod regressor;
pub mod rls;
pub mod stacks;

pub use controller::{Controller, Reference, Telemetry};
pub use error::{AdaptError, StepStatus};
pub use ilc::{Ilc, IlcSettings};
pub use mrac::{Mrac, MracSettings, OmegaPath};
pub use pid::{Pid, PidSettings};
pub use pso::{Bounds, PsoSettings, Swarm};
pub use regressor::{GrubRegressor, KingLouieRegressor, Regressor};
pub use rls::{Rls, RlsSettings};
