//! King Louie's Coupling-Torque MPC of links 2–4 (N = 150, N_u = 10, 100 Hz) with the
//! offset-free estimate, as the shipped `king_louie/steps_nominal_3lb` scenario builds
//! it: `CtMpcSettings::default()` on the arm model with the payload the controller
//! believes. The replay data carries that payload, the goals, the start state and
//! pressures, and the measurements of a host run.

#![no_std]
#![no_main]

use cortex_m_rt::entry;
use nalgebra::SVector;
use softctl_adapt::reference::Steps;
use softctl_adapt::stacks::king_louie::{CtMpcSettings, CtMpcStack, NL, NU, NY};
use softctl_adapt::Controller;
use softctl_firmware::{calibrate, fail, finish, step_line, Clock, Data, Stack};
use softctl_plant::king_louie::{KingLouie, INPUTS, STATES};

static REPLAY: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/king_louie.bin"));

/// Most goal rows a replay may carry.
const MAX_GOALS: usize = 32;

#[entry]
fn main() -> ! {
    let peripherals =
        cortex_m::Peripherals::take().unwrap_or_else(|| fail(format_args!("no peripherals")));
    let clock = Clock::start(peripherals.SYST);
    calibrate(&clock);

    let mut data = Data::new(REPLAY);
    let dt = data.value();
    let ticks = data.count();
    if (data.count(), data.count()) != (NY, NU) {
        fail(format_args!("replay data is not a King Louie run"));
    }
    let n_goals = data.count();
    if n_goals == 0 || n_goals > MAX_GOALS {
        fail(format_args!("{n_goals} goal rows (1–{MAX_GOALS})"));
    }
    let mut goals = [[0.0; NL]; MAX_GOALS];
    for g in goals.iter_mut().take(n_goals) {
        *g = data.array::<NL>();
    }
    let hold = data.value();
    let model_payload = data.value();
    let x0 = SVector::<f64, STATES>::from(data.array::<STATES>());
    let u0 = SVector::<f64, INPUTS>::from(data.array::<INPUTS>());
    if data.remaining() != ticks * NY {
        fail(format_args!(
            "replay data holds {} values for {ticks} ticks",
            data.remaining()
        ));
    }
    let reference = Steps {
        goals: &goals[..n_goals],
        hold,
    };
    let mut model = KingLouie::default();
    model.set_payload(model_payload);
    let settings = CtMpcSettings {
        model,
        dt,
        ..CtMpcSettings::default()
    };
    let stack: &'static mut CtMpcStack = cortex_m::singleton!(: CtMpcStack =
        CtMpcStack::new(&settings, &x0, &u0).unwrap_or_else(|e| fail(format_args!("{e}"))))
    .unwrap_or_else(|| fail(format_args!("built twice")));

    let painted = Stack::paint();
    for k in 0..ticks {
        let y = SVector::<f64, NY>::from(data.array::<NY>());
        let t = k as f64 * dt;
        let start = clock.now();
        let (u, _status) = stack.step(t, &y, &reference);
        let cost = clock.since(start);
        step_line(k, cost, u.as_slice());
    }
    finish(&painted, core::mem::size_of::<CtMpcStack>())
}
