//! A counting global allocator proves that the embedded control path never touches
//! the heap: 10 000 steps of the Grub MPC and of Coupling-Torque MPC after setup,
//! including model re-setups, warm starts and NaN inputs.

// A global allocator can only be written with `unsafe`: this file forwards to the
// system allocator and counts, nothing more. The crate itself has no unsafe code.
#![allow(unsafe_code)]

use nalgebra::{SMatrix, SVector, Vector1, Vector2, Vector4};
use softctl_mpc::coupling_torque::CouplingTorqueMpc;
use softctl_mpc::{GrubMpc, Limits, LinearModel, MpcSettings, Preview, Scaling, Weights};
use softctl_plant::{grub::Grub, king_louie::KingLouie, zoh};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    // Per thread, so the test harness's own threads do not count; const-initialised,
    // so reading it never allocates.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const P_MAX: f64 = 137_895.0;

fn joint_limits() -> Limits<2, 1> {
    Limits {
        u_min: SVector::zeros(),
        u_max: SVector::repeat(P_MAX),
        du_max: SVector::repeat(8_000.0),
        y_min: Vector1::new(-1.0),
        y_max: Vector1::new(1.0),
        ..Limits::default()
    }
}

fn joint_weights() -> Weights<2, 1> {
    Weights {
        q: SMatrix::from_element(100.0),
        q_terminal: Some(SMatrix::from_element(1000.0)),
        r: SMatrix::from_diagonal_element(1e-12),
        r_delta: SMatrix::from_diagonal_element(1e-9),
    }
}

#[test]
fn ten_thousand_steps_allocate_nothing() {
    let grub = Grub::default();
    let c = SMatrix::<f64, 1, 4>::new(0.0, 1.0, 0.0, 0.0);
    let dt = 0.02;
    let dis = zoh(&grub.paper_form(&Vector4::zeros()), dt);
    let model = LinearModel::from_discrete(&dis, c);
    let settings = MpcSettings::default();
    let scaling = Scaling::inputs(1000.0);
    let mut mpc = Box::new(
        GrubMpc::new(
            &model,
            &joint_weights(),
            &joint_limits(),
            &scaling,
            &MpcSettings {
                control_horizon: Some(10),
                ..settings
            },
        )
        .unwrap(),
    );

    let arm = KingLouie::default();
    let mut xa = SVector::<f64, 16>::from_fn(|i, _| if i >= 8 { 30_000.0 } else { 0.0 });
    let mut ua = SVector::<f64, 8>::repeat(30_000.0);
    let mut ct = Box::new(
        CouplingTorqueMpc::<3, 10, 21, 38>::new(
            [1, 2, 3],
            0.05,
            &arm.paper_form(&xa),
            &xa,
            &[joint_weights(); 3],
            &[joint_limits(); 3],
            &scaling,
            &settings,
        )
        .unwrap(),
    );

    let mut x = Vector4::zeros();
    let mut u = Vector2::zeros();
    let mut optimal = 0;
    let before = allocations();
    for t in 0..10_000 {
        // Grub: a moving preview, the model re-set every 100 steps, a NaN now and then.
        let s: [SVector<f64, 1>; 20] =
            core::array::from_fn(|k| Vector1::new(0.6 * libm::sin(0.002 * (t + k) as f64)));
        if t % 100 == 0 {
            let d = zoh(&grub.paper_form(&x), dt);
            mpc.set_model(&LinearModel::from_discrete(&d, c)).unwrap();
        }
        let x_in = if t % 997 == 0 {
            Vector4::new(f64::NAN, 0.0, 0.0, 0.0)
        } else {
            x
        };
        let step = mpc.step(&x_in, &u, Preview::Sequence(&s), Preview::Held(dis.d));
        optimal += step.info.status.is_optimal() as usize;
        u = step.u;
        x = model.a * x + model.b * u + dis.d;
        // Coupling-Torque MPC on the arm every tenth step (re-condensed each time).
        if t % 10 == 0 {
            let form = arm.paper_form(&xa);
            let sp = [0.3, -0.2, 0.25].map(|v| Preview::Held(Vector1::new(v)));
            let step = ct.step(&form, &xa, &ua, &sp, &[SVector::zeros(); 3]);
            ua = step.u;
            xa = form.eval(&xa, &ua) * 0.001 + xa;
        }
    }
    let after = allocations();
    assert_eq!(after - before, 0, "heap allocations in the control path");
    assert!(optimal > 9_900, "only {optimal} optimal steps");
}
