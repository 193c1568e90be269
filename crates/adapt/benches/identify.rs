//! Muscle identification benchmark (placeholder until written).
fn main() {}
