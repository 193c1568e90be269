//! Paper B's ankle robot (CARR) under the single-model muscle MPC (T = 10, q = 1,
//! r = 20), as the shipped `carr/x_axis_mpc_single` scenario builds it: the replay
//! data carries the Eq 8 models the host identified by PSO on the simulated plant, the
//! operating point's scaled lengths, the Table 3 sine and the measured angles.

#![no_std]
#![no_main]

use cortex_m_rt::entry;
use nalgebra::Vector2;
use softctl_adapt::reference::Sine;
use softctl_adapt::stacks::carr::{CarrSettings, CarrStack, MuscleControl, NU, NY};
use softctl_adapt::Controller;
use softctl_firmware::{calibrate, fail, finish, step_line, Clock, Data, Stack};
use softctl_plant::carr::{Carr, LengthScale, MUSCLES};
use softctl_plant::pam_linear::PamLinear;

static REPLAY: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/carr.bin"));

/// The MPC loops keep no ILC buffer.
type Buffer = &'static mut [f64];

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
        fail(format_args!("replay data is not a CARR run"));
    }
    let amplitude = data.array::<2>();
    let frequency = data.array::<2>();
    let length_op = data.array::<MUSCLES>();
    let models: [PamLinear; MUSCLES] = core::array::from_fn(|_| {
        let [p1, p2, p3] = data.array::<3>();
        PamLinear { p1, p2, p3 }
    });
    let (q, r) = (data.value(), data.value());
    if data.remaining() != ticks * NY {
        fail(format_args!(
            "replay data holds {} values for {ticks} ticks",
            data.remaining()
        ));
    }
    let reference = Sine::new(amplitude, frequency);
    let settings = CarrSettings {
        carr: Carr::default(),
        scale: LengthScale::default(),
        dt,
        length_op,
        control: MuscleControl::Mpc { models, q, r },
    };
    let stack: &'static mut CarrStack<Buffer> = cortex_m::singleton!(: CarrStack<Buffer> =
        CarrStack::new(&settings, None).unwrap_or_else(|e| fail(format_args!("{e}"))))
    .unwrap_or_else(|| fail(format_args!("built twice")));

    let painted = Stack::paint();
    for k in 0..ticks {
        let y = Vector2::from(data.array::<NY>());
        let t = k as f64 * dt;
        let start = clock.now();
        let (u, _status) = stack.step(t, &y, &reference);
        let cost = clock.since(start);
        step_line(k, cost, u.as_slice());
    }
    finish(&painted, core::mem::size_of::<CarrStack<Buffer>>())
}
