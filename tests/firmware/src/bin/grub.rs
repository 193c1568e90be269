//! Paper A's Grub under MRAC/MPC (Eq 7), as the shipped `grub/table1_mrac_mpc`
//! scenario builds it: the library's default MPC on the I = 0.1 kg·m² model at 20 Hz,
//! `GrubMpcSettings::designed_mrac` on that model, θ₀ = 0. The replay data carries the goals, the model's
//! inertia and the measurements of a host run.

#![no_std]
#![no_main]

use cortex_m_rt::entry;
use softctl_adapt::mrac::OmegaPath;
use softctl_adapt::reference::Steps;
use softctl_adapt::stacks::grub::{model_with_inertia, GrubMpcSettings, GrubMpcStack, NU, NY};
use softctl_firmware::{fail, Replay};

static REPLAY: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/grub.bin"));

#[entry]
fn main() -> ! {
    let mut replay = Replay::begin(REPLAY, "Grub", NY, NU);
    let (goals, n_goals) = replay.goals::<1, 32>();
    let hold = replay.data.value();
    let inertia = replay.data.value();
    let dt = replay.dt;
    let reference = Steps {
        goals: &goals[..n_goals],
        hold,
    };
    let model = model_with_inertia(inertia);
    let settings = GrubMpcSettings {
        model,
        dt,
        mrac: Some(GrubMpcSettings::designed_mrac(
            &model,
            dt,
            OmegaPath::PredictionModel,
            softctl_adapt::stacks::grub::ADAPTATION_TIME_S,
        )),
        ..GrubMpcSettings::default()
    };
    let stack: &'static mut GrubMpcStack = cortex_m::singleton!(: GrubMpcStack =
        GrubMpcStack::new(&settings).unwrap_or_else(|e| fail(format_args!("{e}"))))
    .unwrap_or_else(|| fail(format_args!("built twice")));
    replay.run(stack, &reference, core::mem::size_of::<GrubMpcStack>())
}
