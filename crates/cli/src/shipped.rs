//! The shipped scenarios (`scenarios/` at the workspace root), embedded at build time:
//! `softctl scenarios` lists them, and a path that is not a file but names one of them
//! (`grub/default`, `scenarios/grub/default.toml`) runs it from any folder.

include!(concat!(env!("OUT_DIR"), "/shipped.rs"));

/// The built-in default: paper A's Grub with 3 lb under nominal MPC.
pub const DEFAULT: &str = "grub/default.toml";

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
