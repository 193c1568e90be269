//! softctl-mpc.
#![cfg_attr(not(feature = "std"), no_std)]
