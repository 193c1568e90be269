//! The closed loop: a plant integrated at its own rate, a controller sampled at the
//! control rate, the input held in between (a zero-order hold, as on the hardware).

use nalgebra::SVector;
use softctl_plant::noise::SensorNoise;
use softctl_plant::{simulate_hold, Measured, Plant};

/// Timing of a closed-loop run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopTiming {
    /// Controller sample time, s.
    pub dt_control: f64,
    /// RK4 steps of the plant per control sample.
    pub substeps: usize,
    /// Length of the run, s.
    pub duration: f64,
}

impl LoopTiming {
    /// Number of control ticks in the run.
    pub fn ticks(&self) -> usize {
        (self.duration / self.dt_control).round() as usize
    }
}

/// One control tick as the logger sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tick<const NX: usize, const NU: usize, const NY: usize> {
    /// Simulated time at the tick, s.
    pub t: f64,
    /// True state at the tick.
    pub x: SVector<f64, NX>,
    /// Measurement the controller saw (with noise).
    pub y: SVector<f64, NY>,
    /// Input the controller chose, as applied to the plant (after saturation).
    pub u: SVector<f64, NU>,
}

/// Runs `controller` against `plant` from `x0`. At each tick the plant's measurement
/// (plus `noise`) goes to `controller(t, y)`; its input, saturated as the hardware
/// would, is held over `substeps` RK4 steps. `log` sees every tick. Returns the
/// final state.
pub fn run<P, C, L, const NX: usize, const NU: usize, const NY: usize>(
    plant: &P,
    x0: SVector<f64, NX>,
    timing: LoopTiming,
    noise: &mut SensorNoise<NY>,
    mut controller: C,
    mut log: L,
) -> SVector<f64, NX>
where
    P: Plant<NX, NU> + Measured<NX, NY>,
    C: FnMut(f64, &SVector<f64, NY>) -> SVector<f64, NU>,
    L: FnMut(&Tick<NX, NU, NY>),
{
    let mut x = x0;
    for k in 0..timing.ticks() {
        let t = k as f64 * timing.dt_control;
        let y = noise.corrupt(&plant.measure(&x));
        let u = plant.saturate(&controller(t, &y));
        log(&Tick { t, x, y, u });
        x = simulate_hold(plant, t, &x, &u, timing.dt_control, timing.substeps);
    }
    x
}
