//! The `softctl` binary as a user meets it: bad input exits non-zero with a message
//! naming what is wrong and never a panic; good input does its job.

use std::process::Command;

fn softctl(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_softctl"))
        .args(args)
        .output()
        .expect("the binary runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_values_name_their_field_and_exit_one_without_a_panic() {
    for (args, words) in [
        (vec!["grub", "--model-inertia", "-1"], "model_inertia"),
        (vec!["grub", "--payload-lb", "nan"], "payload_kg"),
        (
            vec!["grub", "--controller", "mrac-mpc", "--gamma", "-1"],
            "mrac_gamma",
        ),
        (vec!["urdf", "--payload-lb", "-2"], "--payload-lb"),
        (vec!["king-louie", "--payload-lb", "-2"], "payload_kg"),
    ] {
        let (code, _, err) = softctl(&args);
        assert_eq!(code, 1, "{args:?}: {err}");
        assert!(err.contains(words), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn an_unwritable_log_path_is_named() {
    let (code, _, err) = softctl(&["grub", "--out", "/proc/softctl-no-such-dir/run.mcap"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("/proc/softctl-no-such-dir/run.mcap"), "{err}");
}

#[test]
fn unknown_arguments_are_usage_errors() {
    let (code, _, err) = softctl(&["grub", "--no-such-flag"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--no-such-flag"));
}

#[test]
fn urdf_prints_the_arm() {
    let (code, out, err) = softctl(&["urdf", "--payload-lb", "3"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.starts_with("<?xml"));
    assert_eq!(out.matches("type=\"revolute\"").count(), 4);
}
