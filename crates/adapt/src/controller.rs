//! The interface every controller stack implements: one tick from a measurement and a
//! reference to an input and a status, and a reset.
//!
//! A stack is built once (its settings validated, its solver's workspace sized by
//! const generics) and then stepped by whatever drives the robot: the scenario runner
//! in simulation, a firmware's control task, a Python node. [`Controller::step`] never
//! allocates and never returns a non-finite input.
//!
//! ```
//! use nalgebra::{SVector, Vector1};
//! use softctl_adapt::controller::{Controller, Reference, Telemetry};
//!
//! /// u = k (r − y), a proportional controller.
//! struct Proportional(f64);
//!
//! #[derive(Clone, Copy, Debug)]
//! struct Error(f64);
//! impl Telemetry for Error {
//!     const FIELDS: &'static [(&'static str, &'static str)] = &[("error", "r − y")];
//!     fn values(&self, out: &mut [f64]) {
//!         out[0] = self.0;
//!     }
//! }
//!
//! impl Controller<1, 1, 1> for Proportional {
//!     type Status = Error;
//!     fn step(&mut self, t: f64, y: &SVector<f64, 1>, r: &dyn Reference<1>) -> (SVector<f64, 1>, Error) {
//!         let e = r.at(t)[0] - y[0];
//!         (Vector1::new(self.0 * e), Error(e))
//!     }
//!     fn reset(&mut self) {}
//! }
//!
//! let mut c = Proportional(2.0);
//! let (u, status) = c.step(0.0, &Vector1::new(0.25), &Vector1::new(1.0));
//! assert_eq!(u[0], 1.5);
//! assert_eq!(status.0, 0.75);
//! ```

use nalgebra::SVector;

/// A reference signal of `NR` channels, known at any time (so that a predictive
/// controller can preview it over its horizon).
pub trait Reference<const NR: usize> {
    /// The reference at time `t`, s.
    fn at(&self, t: f64) -> SVector<f64, NR>;
}

/// A constant vector is a held setpoint.
impl<const NR: usize> Reference<NR> for SVector<f64, NR> {
    fn at(&self, _t: f64) -> SVector<f64, NR> {
        *self
    }
}

/// Any `Fn(t) -> r` is a reference.
impl<const NR: usize, F: Fn(f64) -> SVector<f64, NR>> Reference<NR> for F {
    fn at(&self, t: f64) -> SVector<f64, NR> {
        self(t)
    }
}

/// What a stack reports about one tick, as named numbers: the fields a log records.
pub trait Telemetry {
    /// `(name, description)` of every field, in the order [`Telemetry::values`] writes
    /// them. Names carry their unit (`omega_rad_s2`).
    const FIELDS: &'static [(&'static str, &'static str)];

    /// Writes the fields into `out[..FIELDS.len()]`.
    fn values(&self, out: &mut [f64]);

    /// Whether every solve of the tick ended optimal (`true` for stacks without a
    /// solver). A runner counts the ticks where it did not.
    fn solved(&self) -> bool {
        true
    }
}

/// A controller stack with `NY` measurements, `NU` inputs and `NR` reference channels.
pub trait Controller<const NY: usize, const NU: usize, const NR: usize> {
    /// What one tick reports (solver status, θ, Ω, estimates).
    type Status: Copy + Telemetry;

    /// One tick at time `t` from measurement `y` and the reference `r`: the input to
    /// apply until the next tick, always finite and inside the actuators' range.
    fn step(
        &mut self,
        t: f64,
        y: &SVector<f64, NY>,
        r: &dyn Reference<NR>,
    ) -> (SVector<f64, NU>, Self::Status);

    /// A measurement taken between ticks, at time `t`, when the sensors sample faster
    /// than the controller ticks (the runner's `sensor_dt`): estimators that run at the
    /// sensor rate read it; the default ignores it. The tick's own measurement comes
    /// with [`Controller::step`], not here.
    fn observe(&mut self, t: f64, y: &SVector<f64, NY>) {
        let _ = (t, y);
    }

    /// Back to the state right after construction (adapted parameters included).
    fn reset(&mut self);

    /// Tells the controller's model that the payload is now `mass` kg (a payload event
    /// the controller knows of). Returns `false` if this stack's model has no payload,
    /// in which case nothing changed.
    fn set_model_payload(&mut self, mass: f64) -> bool {
        let _ = mass;
        false
    }
}
