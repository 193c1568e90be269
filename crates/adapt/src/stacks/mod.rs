//! The controller stacks of both papers, each behind [`Controller`](crate::controller::Controller):
//!
//! | stack | robot | controllers |
//! |---|---|---|
//! | [`grub::GrubPidStack`] | Grub | ISA PID on the pressure difference |
//! | [`grub::GrubMpcStack`] | Grub | nominal MPC, MRAC/MPC (Eq 7), MRAC on u (Eq 12); RLS inertia alongside |
//! | [`king_louie::CtMpcStack`] | King Louie | Coupling-Torque MPC: paper-nominal, with the offset-free estimate, MRAC/MPC (Eq 7, Eq 12) |
//! | [`carr::CarrStack`] | CARR | PID, ILC, single- and dual-model MPC, per muscle |
//!
//! Each is `no_std` and allocation-free per tick; a scenario runner, a firmware loop
//! and the Python wheel step the same code.

pub mod carr;
pub mod grub;
pub mod king_louie;
