//! Paper A's Grub under MRAC/MPC (Eq 7), as the shipped `grub/table1_mrac_mpc`
//! scenario builds it: the library's default MPC on the I = 0.1 kg·m² model at 20 Hz,
//! `GrubMpcSettings::paper_mrac`, θ₀ = 0. The replay data carries the goals, the model's
//! inertia and the measurements of a host run.

#![no_std]
#![no_main]

use cortex_m_rt::entry;
use nalgebra::Vector3;
use softctl_adapt::mrac::OmegaPath;
use softctl_adapt::reference::Steps;
use softctl_adapt::stacks::grub::{model_with_inertia, GrubMpcSettings, GrubMpcStack, NU, NY};
use softctl_adapt::Controller;
use softctl_firmware::{calibrate, fail, finish, step_line, Clock, Data, Stack};

static REPLAY: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/grub.bin"));

/// Most goals a replay may carry.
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
        fail(format_args!("replay data is not a Grub run"));
    }
    let n_goals = data.count();
    if n_goals == 0 || n_goals > MAX_GOALS {
        fail(format_args!("{n_goals} goals (1–{MAX_GOALS})"));
    }
    let mut goals = [[0.0; 1]; MAX_GOALS];
    for g in goals.iter_mut().take(n_goals) {
        *g = [data.value()];
    }
    let hold = data.value();
    let inertia = data.value();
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
    let settings = GrubMpcSettings {
        model: model_with_inertia(inertia),
        dt,
        mrac: Some(GrubMpcSettings::paper_mrac(dt, OmegaPath::PredictionModel)),
        ..GrubMpcSettings::default()
    };
    let stack: &'static mut GrubMpcStack = cortex_m::singleton!(: GrubMpcStack =
        GrubMpcStack::new(&settings).unwrap_or_else(|e| fail(format_args!("{e}"))))
    .unwrap_or_else(|| fail(format_args!("built twice")));

    let painted = Stack::paint();
    for k in 0..ticks {
        let y = Vector3::from(data.array::<NY>());
        let t = k as f64 * dt;
        let start = clock.now();
        let (u, _status) = stack.step(t, &y, &reference);
        let cost = clock.since(start);
        step_line(k, cost, u.as_slice());
    }
    finish(&painted, core::mem::size_of::<GrubMpcStack>())
}
