//! Simulated pneumatic soft robots for softctl.
//!
//! Continuous-time truth models `ẋ = f(t, x, u)` of the robots in the two reference
//! papers, their parameters with sources, a fixed-step RK4 integrator, linearisation
//! and exact zero-order-hold discretisation into the affine model an MPC predicts with.
//!
//! - [`joint`] — one antagonistic pneumatic joint (paper A Eq 1–5).
//! - [`grub`] — the 1-DoF inverted-pendulum "Grub" with a tip payload.
//! - [`rigid_body`] — recursive Newton–Euler and composite-rigid-body algorithms for a
//!   serial chain of revolute joints.
//! - [`yaw_planar`] — the same dynamics in closed form for a yaw joint carrying a planar
//!   chain (King Louie's shape).
//! - [`king_louie`] — the 4-DoF "King Louie" arm: rigid body + four antagonistic joints,
//!   a removable end-effector payload, URDF export.
//! - [`carr`] — paper B's ankle robot: kinematics, muscle force model, truth plant.
//! - [`pam_linear`] — paper B's per-muscle linear model (Eq 8).
//! - [`dynamics`], [`rk4`], [`linearize`](mod@linearize), [`discretize`], [`noise`] — shared machinery.
//!
//! Everything here is `no_std` without `alloc` when built with
//! `--no-default-features`: state, input and output sizes are const generics and no
//! function allocates.
#![cfg_attr(not(feature = "std"), no_std)]

pub mod carr;
pub mod discretize;
pub mod dynamics;
pub mod grub;
pub mod joint;
pub mod king_louie;
pub mod linearize;
pub mod muscle;
pub mod noise;
pub mod pam_linear;
pub mod rigid_body;
pub mod rk4;
pub mod tanh;
pub mod units;
pub mod urdf;
pub mod yaw_planar;

pub use discretize::{zoh, DiscreteAffine};
pub use dynamics::{Measured, Plant};
pub use linearize::{linearize, ContinuousAffine};
pub use rk4::{rk4_step, simulate_hold};
