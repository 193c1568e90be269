#![doc = include_str!("../README.md")]
#![cfg_attr(not(feature = "std"), no_std)]

pub mod error;
pub mod identify;
pub mod ilc;
pub mod mrac;
pub mod pid;
pub mod pso;
pub mod regressor;
pub mod rls;

pub use error::{AdaptError, StepStatus};
