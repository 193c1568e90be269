//! Property tests of every shipped controller stack's step: for arbitrary measurement
//! sequences — plausible values, huge ones, NaN and ±∞ mixed in any order — every input
//! stays finite and inside its box, and where the stack limits the input's rate (the
//! MPCs' valve slew, with Ω in the prediction model or off), inside the rate window.
//! Eq 12 adds `−Ω g` after the MPC and clamps to the box only, so its rate is not
//! limited: for it the box is checked.

use nalgebra::SVector;
use proptest::prelude::*;
use softctl_adapt::mrac::OmegaPath;
use softctl_adapt::reference::{Sine, Steps};
use softctl_adapt::stacks::carr::{
    scaled_lengths, CarrSettings, CarrStack, MuscleControl, OPERATING_VOLTAGE,
};
use softctl_adapt::stacks::grub::{
    GrubMpcSettings, GrubMpcStack, GrubPidSettings, GrubPidStack, BASE_PRESSURE,
};
use softctl_adapt::stacks::king_louie::{resting_state, CtMpcSettings, CtMpcStack};
use softctl_adapt::{Controller, Reference};
use softctl_plant::carr::{Carr, LengthScale, MUSCLES};
use softctl_plant::king_louie::{KingLouie, JOINTS};
use softctl_plant::pam_linear::PamLinear;
use softctl_plant::units::PA_PER_PSI;
use softctl_plant::Measured;

/// One sensor sample: near `nominal ± spread` mostly, sometimes absurd or non-finite.
fn sample(nominal: f64, spread: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => (-1.0..1.0f64).prop_map(move |f| nominal + f * spread),
        1 => prop_oneof![Just(1e300), Just(-1e300), (-1e6..1e6f64)],
        1 => prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)],
    ]
}

/// `ticks` measurements of `N` channels around `nominal` (± `spread` each).
fn sequence<const N: usize>(
    nominal: [f64; N],
    spread: [f64; N],
    ticks: usize,
) -> impl Strategy<Value = Vec<SVector<f64, N>>> {
    let one: Vec<_> = (0..N).map(|i| sample(nominal[i], spread[i])).collect();
    proptest::collection::vec(
        one.prop_map(|v| SVector::<f64, N>::from_fn(|i, _| v[i])),
        ticks,
    )
}

/// Steps `controller` through `ys`; every input finite, in `[lo, hi]`, and (with
/// `rate`) within `rate` of the previous one, starting from `u0`.
fn check<C, const NY: usize, const NU: usize, const NR: usize>(
    controller: &mut C,
    ys: &[SVector<f64, NY>],
    reference: &dyn Reference<NR>,
    dt: f64,
    (lo, hi): (f64, f64),
    rate: Option<(f64, SVector<f64, NU>)>,
) -> Result<(), TestCaseError>
where
    C: Controller<NY, NU, NR>,
{
    let mut prev = rate.map(|(_, u0)| u0);
    for (k, y) in ys.iter().enumerate() {
        let (u, _) = controller.step(k as f64 * dt, y, reference);
        prop_assert!(
            u.iter().all(|v| v.is_finite() && *v >= lo && *v <= hi),
            "tick {k}: y {y:?} gave u {u:?}"
        );
        if let (Some((du, _)), Some(p)) = (rate, prev) {
            let worst = (u - p).amax();
            prop_assert!(worst <= du * (1.0 + 1e-9), "tick {k}: |Δu| {worst} > {du}");
        }
        prev = Some(u);
    }
    Ok(())
}

const P_MAX: f64 = 20.0 * PA_PER_PSI;

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn the_grub_stacks_keep_their_inputs_in_the_box_and_the_rate_window(
        ys in sequence([0.0, BASE_PRESSURE, BASE_PRESSURE], [1.0, 1e5, 1e5], 40),
        path in prop_oneof![Just(None), Just(Some(OmegaPath::PredictionModel)), Just(Some(OmegaPath::Input))],
    ) {
        let goals = Steps { goals: &[[0.0], [0.3], [-0.2]], hold: 0.5 };
        let settings = GrubMpcSettings {
            mrac: path.map(|p| GrubMpcSettings::designed_mrac(&GrubMpcSettings::default().model, 0.05, p, softctl_adapt::stacks::grub::ADAPTATION_TIME_S)),
            ..GrubMpcSettings::default()
        };
        let mut mpc = GrubMpcStack::new(&settings).unwrap();
        let rate = (path != Some(OmegaPath::Input))
            .then_some((settings.du_max, SVector::repeat(BASE_PRESSURE)));
        check(&mut mpc, &ys, &goals, 0.05, (0.0, P_MAX), rate)?;
        let mut pid = GrubPidStack::new(&GrubPidSettings::default()).unwrap();
        check(&mut pid, &ys, &goals, 0.01, (0.0, P_MAX), None)?;
    }

    #[test]
    fn the_king_louie_stacks_keep_their_inputs_in_the_box_and_the_rate_window(
        ys in sequence(
            [0.0, 0.0, 0.0, 0.0, 5e4, 5e4, 5e4, 5e4, 5e4, 5e4, 5e4, 5e4],
            [1.0, 1.0, 1.0, 1.0, 1e5, 1e5, 1e5, 1e5, 1e5, 1e5, 1e5, 1e5],
            12,
        ),
        path in prop_oneof![Just(None), Just(Some(OmegaPath::PredictionModel)), Just(Some(OmegaPath::Input))],
    ) {
        let arm = KingLouie::default();
        let (x0, u0) = resting_state(&arm, &SVector::<f64, JOINTS>::zeros());
        let settings = CtMpcSettings {
            mrac: path.map(|p| CtMpcSettings::designed_mrac(&KingLouie::default(), 0.01, p, false, softctl_adapt::stacks::king_louie::ADAPTATION_TIME_S)),
            ..CtMpcSettings::default()
        };
        let mut stack = CtMpcStack::new(&settings, &x0, &u0).unwrap();
        let goals = nalgebra::Vector3::new(0.3, -0.2, 0.1);
        // The measurement is `[q, p⁺, p⁻]` of four joints; start from the arm's own.
        let y0 = arm.measure(&x0);
        let ys: Vec<_> = std::iter::once(y0).chain(ys).collect();
        let rate = (path != Some(OmegaPath::Input)).then_some((settings.du_max, u0));
        check(&mut stack, &ys, &goals, 0.01, (0.0, P_MAX), rate)?;
    }

    #[test]
    fn the_carr_stacks_keep_their_voltages_in_zero_to_ten(
        ys in sequence([0.0, 0.0], [0.3, 0.3], 40),
        pid in any::<bool>(),
    ) {
        let carr = Carr::default();
        let x0 = carr.equilibrium(&[OPERATING_VOLTAGE; MUSCLES]).unwrap();
        let scale = LengthScale::default();
        let control = if pid {
            MuscleControl::Pid(softctl_adapt::pid::IsaGains { kc: 0.5, ti: 0.3, td: 0.0 })
        } else {
            MuscleControl::mpc(
                [PamLinear::from_array([97.7, 11.6, 84.5]); MUSCLES],
                1.0,
                20.0,
            )
        };
        let settings = CarrSettings {
            carr,
            scale,
            dt: 0.05,
            length_op: scaled_lengths(&carr, &scale, &carr.measure(&x0)),
            control,
        };
        let mut stack = CarrStack::<Vec<f64>>::new(&settings, None).unwrap();
        let reference = Sine::new([0.2, 0.1], [0.05, 0.1]);
        check(&mut stack, &ys, &reference, 0.05, (0.0, 10.0), None)?;
    }
}
