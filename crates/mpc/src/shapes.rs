//! The shipped configurations: concrete sizes for the robots of the two papers, and
//! their memory.
//!
//! Const parameters are `Mpc<NX, NU, NY, N, NZ, NM>` (see [`Mpc`]); `NZ` and `NM` are
//! capacities for the largest control horizon with soft output bounds on, and a
//! shorter control horizon runs in the same type with proportionally less work.
//!
//! | alias | plant | NX NU NY | N | N_u ≤ | NZ | NM | `Mpc` bytes | of which solver |
//! |---|---|---|---|---|---|---|---|---|
//! | [`GrubMpc`] | Grub (paper A), y = q | 4 2 1 | 20 | 10 | 21 | 58 | 39 736 | 22 008 |
//! | [`AnkleMpc`] | one CARR muscle (paper B Eq 8), y = length | 2 1 1 | 10 | 10 | 11 | 29 | 12 472 | 7 192 |
//! | [`JointMpc`] | one King Louie joint (Coupling-Torque MPC), y = q_i | 4 2 1 | 10 | 10 | 21 | 38 | 31 216 | 17 648 |
//! | [`TinyBenchMpc`] | TinyMPC's benchmark size, y = x | 10 4 10 | 10 | 10 | 40 | 0 | 65 776 | 29 928 |
//!
//! Byte counts are `core::mem::size_of` on 64-bit targets (checked by a test); the
//! solver column is [`ActiveSet::MEMORY_BYTES`], whose formula also holds on 32-bit
//! targets. Everything is inline: no heap, so a controller can live in a `static`
//! or on the stack of the control task. Rows: `GrubMpc` has `2·9` rate rows and
//! `2·20` soft joint-limit rows, `AnkleMpc` `9` rate and `2·10` soft length rows,
//! `JointMpc` `2·9` rate and `2·10` soft joint-limit rows; `TinyBenchMpc` has only
//! the input box (simple bounds), like TinyMPC's benchmark.

use crate::active_set::ActiveSet;
use crate::mpc::Mpc;

/// The Grub: 4 states `[q̇, q, p⁺, p⁻]`, 2 inputs `[p⁺_des, p⁻_des]`, output `q`,
/// `N = 20`, `N_u ≤ 10` (the shipped stack's control horizon).
pub type GrubMpc = Mpc<4, 2, 1, 20, 21, 58>;
/// One CARR muscle (paper B Eq 8): 2 states `[x, ẋ]`, 1 input (V), output `x`,
/// `N = 10` (paper B's `T`).
pub type AnkleMpc = Mpc<2, 1, 1, 10, 11, 29>;
/// One King Louie joint in Coupling-Torque MPC:
/// 4 states, 2 inputs, output `q_i`, `N = 10`.
pub type JointMpc = Mpc<4, 2, 1, 10, 21, 38>;
/// TinyMPC's benchmark size: 10 states, 4 inputs, all states as outputs, `N = 10`.
pub type TinyBenchMpc = Mpc<10, 4, 10, 10, 40, 0>;

/// `size_of::<GrubMpc>()` on 64-bit targets.
pub const GRUB_MPC_BYTES: usize = 39_736;
/// `size_of::<AnkleMpc>()` on 64-bit targets.
pub const ANKLE_MPC_BYTES: usize = 12_472;
/// `size_of::<JointMpc>()` on 64-bit targets.
pub const JOINT_MPC_BYTES: usize = 31_216;
/// `size_of::<TinyBenchMpc>()` on 64-bit targets.
pub const TINY_BENCH_MPC_BYTES: usize = 65_776;

/// The embedded solver's share of each, from [`ActiveSet::MEMORY_BYTES`].
pub const SOLVER_BYTES: [(&str, usize); 4] = [
    ("GrubMpc", ActiveSet::<21, 58>::MEMORY_BYTES),
    ("AnkleMpc", ActiveSet::<11, 29>::MEMORY_BYTES),
    ("JointMpc", ActiveSet::<21, 38>::MEMORY_BYTES),
    ("TinyBenchMpc", ActiveSet::<40, 0>::MEMORY_BYTES),
];

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::size_of;

    #[test]
    fn documented_sizes_match_the_layout() {
        assert_eq!(size_of::<ActiveSet<21, 58>>(), SOLVER_BYTES[0].1);
        assert_eq!(size_of::<ActiveSet<11, 29>>(), SOLVER_BYTES[1].1);
        assert_eq!(size_of::<ActiveSet<21, 38>>(), SOLVER_BYTES[2].1);
        assert_eq!(size_of::<ActiveSet<40, 0>>(), SOLVER_BYTES[3].1);
        if size_of::<usize>() == 8 {
            assert_eq!(size_of::<GrubMpc>(), GRUB_MPC_BYTES);
            assert_eq!(size_of::<AnkleMpc>(), ANKLE_MPC_BYTES);
            assert_eq!(size_of::<JointMpc>(), JOINT_MPC_BYTES);
            assert_eq!(size_of::<TinyBenchMpc>(), TINY_BENCH_MPC_BYTES);
        }
    }
}
