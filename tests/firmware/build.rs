//! Puts `memory.x` where the linker finds it and embeds the replay data of a host run:
//! `$SOFTCTL_FIRMWARE_DATA/{grub,king_louie,carr}.bin` (default
//! `../../target/firmware/data`), written by the host side of the firmware test.

use std::path::PathBuf;

fn main() {
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    std::fs::copy("memory.x", out.join("memory.x")).expect("memory.x is beside build.rs");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-env-changed=SOFTCTL_FIRMWARE_DATA");
    let data = std::env::var_os("SOFTCTL_FIRMWARE_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("../../target/firmware/data"));
    for name in ["grub", "king_louie", "carr"] {
        let from = data.join(format!("{name}.bin"));
        println!("cargo:rerun-if-changed={}", from.display());
        // A missing file embeds nothing: that image then stops with "replay data ends".
        let bytes = std::fs::read(&from).unwrap_or_default();
        std::fs::write(out.join(format!("{name}.bin")), bytes).expect("OUT_DIR is writable");
    }
}
