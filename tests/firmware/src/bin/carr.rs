//! Paper B's ankle robot (CARR) under the single-model muscle MPC (T = 10, q = 1,
//! r = 20), as the shipped `carr/x_axis_mpc_single` scenario builds it: the replay
//! data carries the Eq 8 models the host identified by PSO on the simulated plant, the
//! operating point's scaled lengths, the Table 3 sine and the measured angles.

#![no_std]
#![no_main]

use cortex_m_rt::entry;
use softctl_adapt::reference::Sine;
use softctl_adapt::stacks::carr::{CarrSettings, CarrStack, MuscleControl, NU, NY};
use softctl_firmware::{fail, Replay};
use softctl_plant::carr::{Carr, LengthScale, MUSCLES};
use softctl_plant::pam_linear::PamLinear;

static REPLAY: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/carr.bin"));

/// The MPC loops keep no ILC buffer.
type Buffer = &'static mut [f64];

#[entry]
fn main() -> ! {
    let mut replay = Replay::begin(REPLAY, "CARR", NY, NU);
    let data = &mut replay.data;
    let amplitude = data.array::<2>();
    let frequency = data.array::<2>();
    let length_op = data.array::<MUSCLES>();
    let models: [PamLinear; MUSCLES] = core::array::from_fn(|_| {
        let [p1, p2, p3] = data.array::<3>();
        PamLinear { p1, p2, p3 }
    });
    let (q, r) = (data.value(), data.value());
    let reference = Sine::new(amplitude, frequency);
    let settings = CarrSettings {
        carr: Carr::default(),
        scale: LengthScale::default(),
        dt: replay.dt,
        length_op,
        control: MuscleControl::mpc(models, q, r),
    };
    let stack: &'static mut CarrStack<Buffer> = cortex_m::singleton!(: CarrStack<Buffer> =
        CarrStack::new(&settings, None).unwrap_or_else(|e| fail(format_args!("{e}"))))
    .unwrap_or_else(|| fail(format_args!("built twice")));
    replay.run(stack, &reference, core::mem::size_of::<CarrStack<Buffer>>())
}
