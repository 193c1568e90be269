//! King Louie under Coupling-Torque MPC (in progress).
