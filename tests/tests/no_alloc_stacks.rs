//! The shipped controller stacks (`softctl_adapt::stacks`) — the very types the
//! scenario runner, the Python wheel and a firmware step — run 10 000 control ticks
//! each without one heap allocation (a counting global allocator), with the plant
//! simulated alongside outside the counted region and a NaN from a sensor now and
//! then, which must never reach an actuator.

// A global allocator can only be written with `unsafe`: this file forwards to the
// system allocator and counts, nothing more.
#![allow(unsafe_code)]

use nalgebra::{SVector, Vector4};
use softctl_adapt::mrac::OmegaPath;
use softctl_adapt::reference::{Sine, Steps};
use softctl_adapt::stacks::carr::{
    scaled_lengths, CarrSettings, CarrStack, MuscleControl, OPERATING_VOLTAGE,
};
use softctl_adapt::stacks::grub::{
    GrubMpcSettings, GrubMpcStack, GrubPidSettings, GrubPidStack, InertiaEstimateSettings,
    BASE_PRESSURE,
};
use softctl_adapt::stacks::king_louie::{resting_state, CtMpcSettings, CtMpcStack};
use softctl_adapt::{Controller, Reference, Telemetry as _};
use softctl_plant::carr::{Carr, LengthScale, MUSCLES};
use softctl_plant::grub::{Grub, GrubParams, PAPER_PAYLOAD_KG};
use softctl_plant::king_louie::{KingLouie, JOINTS};
use softctl_plant::pam_linear::PamLinear;
use softctl_plant::{simulate_hold, Measured, Plant};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Steps `controller` 10 000 times against `plant` from `x0`, counting the
/// allocations of the control ticks alone; every 997th measurement is NaN. Returns
/// the final state and the number of ticks whose solves were all optimal.
fn drive<P, C, const NX: usize, const NU: usize, const NY: usize, const NR: usize>(
    plant: &P,
    mut x: SVector<f64, NX>,
    controller: &mut C,
    reference: &dyn Reference<NR>,
    dt: f64,
    substeps: usize,
) -> (SVector<f64, NX>, usize)
where
    P: Plant<NX, NU> + Measured<NX, NY>,
    C: Controller<NY, NU, NR>,
{
    let (mut counted, mut solved) = (0, 0);
    for k in 0..10_000 {
        let t = k as f64 * dt;
        let mut y = plant.measure(&x);
        if k % 997 == 0 {
            y[0] = f64::NAN;
        }
        let before = allocations();
        let (u, status) = controller.step(t, &y, reference);
        counted += allocations() - before;
        solved += usize::from(status.solved());
        assert!(u.iter().all(|v| v.is_finite()), "tick {k}: {u:?}");
        x = simulate_hold(plant, t, &x, &plant.saturate(&u), dt, substeps);
    }
    assert_eq!(counted, 0, "the control ticks allocated");
    (x, solved)
}

const GRUB_GOALS: [[f64; 1]; 4] = [[0.0], [0.3], [-0.2], [0.1]];

fn loaded_grub() -> Grub {
    Grub::new(GrubParams {
        payload: PAPER_PAYLOAD_KG,
        ..GrubParams::default()
    })
}

#[test]
fn the_shipped_grub_mrac_mpc_stack_with_rls_never_allocates() {
    let grub = loaded_grub();
    let h = 0.05;
    let mut stack = GrubMpcStack::new(&GrubMpcSettings {
        mrac: Some(GrubMpcSettings::designed_mrac(
            &GrubMpcSettings::default().model,
            h,
            OmegaPath::PredictionModel,
            softctl_adapt::stacks::grub::ADAPTATION_TIME_S,
        )),
        inertia_estimate: Some(InertiaEstimateSettings {
            model: grub,
            initial: 0.01,
            sensor_dt: None,
        }),
        ..GrubMpcSettings::default()
    })
    .unwrap();
    let goals = Steps {
        goals: &GRUB_GOALS,
        hold: 5.0,
    };
    let x0 = Vector4::new(0.0, 0.0, BASE_PRESSURE, BASE_PRESSURE);
    let (x, solved) = drive(&grub, x0, &mut stack, &goals, h, 50);
    // Every tick but the NaN ones solves optimally, and the joint tracks its last goal.
    assert!(solved >= 9_980, "only {solved} optimal ticks");
    assert!((x[1] - 0.1).abs() < 0.05, "q = {}", x[1]);
}

#[test]
fn the_shipped_grub_pid_stack_never_allocates() {
    let grub = loaded_grub();
    let mut stack = GrubPidStack::new(&GrubPidSettings::default()).unwrap();
    let goals = Steps {
        goals: &GRUB_GOALS,
        hold: 20.0,
    };
    let x0 = Vector4::new(0.0, 0.0, BASE_PRESSURE, BASE_PRESSURE);
    let (x, _) = drive(&grub, x0, &mut stack, &goals, 0.01, 10);
    assert!((x[1] - 0.1).abs() < 0.05, "q = {}", x[1]);
}

#[test]
fn the_shipped_king_louie_mrac_ct_mpc_stack_never_allocates() {
    let mut arm = KingLouie::default();
    arm.set_payload(1.0);
    let h = 0.01;
    let (x0, u0) = resting_state(&arm, &SVector::<f64, JOINTS>::zeros());
    let mut stack = CtMpcStack::new(
        &CtMpcSettings {
            mrac: Some(CtMpcSettings::designed_mrac(
                &KingLouie::default(),
                h,
                OmegaPath::Input,
                false,
                softctl_adapt::stacks::king_louie::ADAPTATION_TIME_S,
            )),
            ..CtMpcSettings::default()
        },
        &x0,
        &u0,
    )
    .unwrap();
    let goals = Vector::new(0.3, -0.2, 0.1);
    let (x, solved) = drive(&arm, x0, &mut stack, &goals, h, 10);
    assert!(solved >= 9_980, "only {solved} optimal ticks");
    // The arm reached its goals (the stack is live, not idling).
    for (l, g) in goals.iter().enumerate() {
        assert!((x[JOINTS + 1 + l] - g).abs() < 0.05, "link {}: {x}", l + 2);
    }
}

type Vector = nalgebra::Vector3<f64>;

fn carr_stack(
    control: MuscleControl,
    ilc: Option<[(&'static mut [f64], &'static mut [f64]); MUSCLES]>,
) -> (Carr, SVector<f64, 8>, CarrStack<&'static mut [f64]>) {
    let carr = Carr::default();
    let x0 = carr.equilibrium(&[OPERATING_VOLTAGE; MUSCLES]).unwrap();
    let scale = LengthScale::default();
    let settings = CarrSettings {
        carr,
        scale,
        dt: 0.05,
        length_op: scaled_lengths(&carr, &scale, &carr.measure(&x0)),
        control,
    };
    (carr, x0, CarrStack::new(&settings, ilc).unwrap())
}

#[test]
fn the_shipped_carr_mpc_and_ilc_stacks_never_allocate() {
    // Paper B's X-axis experiment, 500 s: 25 wavelengths.
    let reference = Sine::new([0.2, 0.0], [0.05, 0.0]);
    let model = PamLinear::from_array([100.0, 13.8, 235.3]);
    let (carr, x0, mut mpc) = carr_stack(MuscleControl::mpc([model; MUSCLES], 1.0, 20.0), None);
    let (x, solved) = drive(&carr, x0, &mut mpc, &reference, 0.05, 50);
    assert!(solved >= 9_980, "only {solved} optimal ticks");
    assert!(x.iter().all(|v| v.is_finite()));
    // ILC on buffers a firmware would keep in a static (here leaked, once).
    let n = 400;
    let buffers = core::array::from_fn(|_| {
        (
            &mut Vec::leak(vec![OPERATING_VOLTAGE; n])[..],
            &mut Vec::leak(vec![0.0; n])[..],
        )
    });
    let (carr, x0, mut ilc) = carr_stack(MuscleControl::Ilc { gain: 0.2 }, Some(buffers));
    let (x, _) = drive(&carr, x0, &mut ilc, &reference, 0.05, 50);
    assert!(x.iter().all(|v| v.is_finite()));
}

/// Steps `controller` through a sensor fault: `fault(k, y)` corrupts tick k's
/// measurement. Every input stays finite and inside `[lo, hi]`.
fn through_fault<C, const NY: usize, const NU: usize, const NR: usize>(
    controller: &mut C,
    y0: SVector<f64, NY>,
    reference: &dyn Reference<NR>,
    dt: f64,
    (lo, hi): (f64, f64),
    fault: impl Fn(usize, &mut SVector<f64, NY>),
) where
    C: Controller<NY, NU, NR>,
{
    for k in 0..400 {
        let mut y = y0;
        fault(k, &mut y);
        let (u, _) = controller.step(k as f64 * dt, &y, reference);
        assert!(
            u.iter().all(|v| v.is_finite() && *v >= lo && *v <= hi),
            "tick {k}: {u:?}"
        );
    }
}

#[test]
fn nan_bursts_and_a_stuck_sensor_never_reach_an_actuator() {
    let p_max = 20.0 * softctl_plant::units::PA_PER_PSI;
    let burst = |k: usize, y: &mut SVector<f64, 3>| {
        if (100..150).contains(&k) {
            y.fill(f64::NAN);
        } else if (200..220).contains(&k) {
            y[1] = f64::INFINITY;
        }
    };
    // A stuck angle: the sensor repeats one value while the pressures move on.
    let stuck = |k: usize, y: &mut SVector<f64, 3>| {
        y[0] = if k > 50 { 0.2 } else { 0.01 * k as f64 };
        y[1] += 1000.0 * (k as f64 * 0.1).sin();
    };
    let goals = Steps {
        goals: &GRUB_GOALS,
        hold: 5.0,
    };
    let y0 = SVector::<f64, 3>::new(0.0, BASE_PRESSURE, BASE_PRESSURE);
    for mrac in [
        None,
        Some(OmegaPath::PredictionModel),
        Some(OmegaPath::Input),
    ] {
        let settings = GrubMpcSettings {
            mrac: mrac.map(|p| {
                GrubMpcSettings::designed_mrac(
                    &GrubMpcSettings::default().model,
                    0.05,
                    p,
                    softctl_adapt::stacks::grub::ADAPTATION_TIME_S,
                )
            }),
            ..GrubMpcSettings::default()
        };
        let mut stack = GrubMpcStack::new(&settings).unwrap();
        through_fault(&mut stack, y0, &goals, 0.05, (0.0, p_max), burst);
        let mut stack = GrubMpcStack::new(&settings).unwrap();
        through_fault(&mut stack, y0, &goals, 0.05, (0.0, p_max), stuck);
    }
    // King Louie: the whole measurement NaN for a burst.
    let arm = KingLouie::default();
    let (x0, u0) = resting_state(&arm, &SVector::<f64, JOINTS>::zeros());
    let y0 = arm.measure(&x0);
    let mut stack = CtMpcStack::new(
        &CtMpcSettings {
            mrac: Some(CtMpcSettings::designed_mrac(
                &KingLouie::default(),
                0.01,
                OmegaPath::PredictionModel,
                false,
                softctl_adapt::stacks::king_louie::ADAPTATION_TIME_S,
            )),
            ..CtMpcSettings::default()
        },
        &x0,
        &u0,
    )
    .unwrap();
    let goals = nalgebra::Vector3::new(0.3, -0.2, 0.1);
    through_fault(&mut stack, y0, &goals, 0.01, (0.0, p_max), |k, y| {
        if (100..180).contains(&k) {
            y.fill(f64::NAN);
        }
    });
    // The CARR: NaN encoder bursts under MPC.
    let reference = Sine::new([0.2, 0.0], [0.05, 0.0]);
    let model = PamLinear::from_array([100.0, 13.8, 235.3]);
    let (carr, x0, mut mpc) = carr_stack(MuscleControl::mpc([model; MUSCLES], 1.0, 20.0), None);
    through_fault(
        &mut mpc,
        carr.measure(&x0),
        &reference,
        0.05,
        (0.0, 10.0),
        |k, y| {
            if k % 37 < 5 {
                y[k % 2] = f64::NAN;
            }
        },
    );
}
