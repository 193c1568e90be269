//! The shipped scenarios (`scenarios/` at the workspace root), embedded at build time:
//! `softctl scenarios` lists them, and a path that is not a file but names one of them
//! (`grub/default`, `scenarios/grub/default.toml`) runs it from any folder.

include!(concat!(env!("OUT_DIR"), "/shipped.rs"));

/// The built-in default (`softctl` with no scenario): paper A's pick-and-place on King
/// Louie, 3 lb picked up at 90 s and put down at 210 s, unknown to the controllers,
/// side by side under paper A's nominal Coupling-Torque MPC, its MRAC/MPC, and the
/// nominal MPC with softctl's offset-free estimate.
pub const DEFAULT: [&str; 3] = [
    "king_louie/pick_place_paper_nominal.toml",
    "king_louie/pick_place_mrac_mpc.toml",
    "king_louie/pick_place_nominal.toml",
];

/// Python's `run_default`: paper A's Grub with 3 lb under nominal MPC.
pub const GRUB_DEFAULT: &str = "grub/default.toml";

/// The shipped scenario that `name` refers to: its path under `scenarios/` with or
/// without the `scenarios/` prefix and the `.toml` extension.
pub fn find(name: &str) -> Option<(&'static str, &'static str)> {
    let mut parts: Vec<&str> = Vec::new();
    let unified = name.replace('\\', "/");
    for c in unified.split('/') {
        match c {
            "" | "." => {}
            ".." => {
                parts.pop();
            }
            c => parts.push(c),
        }
    }
    let joined = parts.join("/");
    let n = joined.strip_prefix("scenarios/").unwrap_or(&joined);
    let with_ext = if n.ends_with(".toml") {
        n.to_string()
    } else {
        format!("{n}.toml")
    };
    SHIPPED.iter().copied().find(|(p, _)| *p == with_ext)
}

/// The first line of a shipped scenario's `description`, or its `name`.
pub fn summary(text: &str) -> String {
    toml::from_str::<crate::Scenario>(text)
        .ok()
        .and_then(|s| s.description.or(s.name))
        .map(|d| d.lines().next().unwrap_or("").trim().to_string())
        .unwrap_or_default()
}
