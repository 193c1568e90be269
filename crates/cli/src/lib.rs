//! The softctl scenario runner: closed-loop simulation of the plants under the
//! controllers, the papers' metrics, and reference trajectories. The `softctl`
//! binary is a thin command-line layer over this library.

pub mod carr;
pub mod estimate;
pub mod grub;
pub mod king_louie;
pub mod log;
pub mod metrics;
pub mod reference;
pub mod runner;
pub mod setup;
