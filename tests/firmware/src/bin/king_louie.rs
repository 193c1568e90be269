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
use softctl_firmware::{fail, Replay};
use softctl_plant::king_louie::{KingLouie, INPUTS, STATES};

static REPLAY: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/king_louie.bin"));

#[entry]
fn main() -> ! {
    let mut replay = Replay::begin(REPLAY, "King Louie", NY, NU);
    let (goals, n_goals) = replay.goals::<NL, 32>();
    let hold = replay.data.value();
    let model_payload = replay.data.value();
    let x0 = SVector::<f64, STATES>::from(replay.data.array::<STATES>());
    let u0 = SVector::<f64, INPUTS>::from(replay.data.array::<INPUTS>());
    let reference = Steps {
        goals: &goals[..n_goals],
        hold,
    };
    let mut model = KingLouie::default();
    model.set_payload(model_payload);
    let settings = CtMpcSettings {
        model,
        dt: replay.dt,
        ..CtMpcSettings::default()
    };
    let stack: &'static mut CtMpcStack = cortex_m::singleton!(: CtMpcStack =
        CtMpcStack::new(&settings, &x0, &u0).unwrap_or_else(|e| fail(format_args!("{e}"))))
    .unwrap_or_else(|| fail(format_args!("built twice")));
    replay.run(stack, &reference, core::mem::size_of::<CtMpcStack>())
}
