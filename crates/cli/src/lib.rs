//! The softctl scenario runner: scenario files, one closed loop for every robot, sinks
//! (MCAP written while the run goes, memory), the papers' metrics and paper B's
//! identification. The `softctl` binary is a thin command-line layer over this
//! library; the Python wheel calls the same functions.
//!
//! ```text
//! scenarios/*.toml ─► scenario::ScenarioFile (serde, errors with file/line/key)
//!     ─► robots::{grub, king_louie, carr}::prepare (plant, controller stack, reference)
//!     ─► engine::run (plant RK4, controller tick, events) ─► engine::Sink (MCAP, memory)
//!     ─► robots::*::metrics (from what the sink saw)
//! ```

pub mod engine;
pub mod figures;
pub mod identification;
pub mod live;
pub mod log;
pub mod mcap_writer;
pub mod metrics;
pub mod plot;
pub mod reproduce;
pub mod robots;
pub mod scenario;
pub mod scene;
pub mod shipped;
pub mod sweep;

pub use robots::{check, run, run_many, Metrics, RunError, RunOptions, RunOutput};
pub use scenario::{Override, Scenario, ScenarioError, ScenarioFile};
