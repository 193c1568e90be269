//! End-to-end tests across the softctl crates live in `tests/tests/`.
