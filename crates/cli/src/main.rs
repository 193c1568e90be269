//! The `softctl` binary.
fn main() {}
