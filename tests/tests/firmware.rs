//! The shipped controllers on a Cortex-M under QEMU (`tests/firmware`).
//!
//! For each of three shipped scenarios the host runs the scenario, writes what the
//! firmware needs to rebuild the controller (goals, models, start state) and the
//! measurements the controller saw, builds the firmware images with that data
//! embedded, runs each under `qemu-system-arm -icount shift=0`, and checks:
//! - the inputs the firmware computed equal the host's, bit for bit, at every tick;
//! - the instruction clock is calibrated (a block of 40 000 `nop`s reads 40 000);
//! - flash (without the replay data and the clock's calibration block), static RAM and
//!   the stack's high-water mark stay under the budgets below;
//! - no allocator is linked, and the Cortex-M7 image does its doubles on the FPU while
//!   the Cortex-M4F image (single-precision FPU) calls the soft-float routines.
//!
//! It writes `target/firmware/report.md` (the README's "On a microcontroller" table) and
//! prints it. Where QEMU or the Cortex-M target is missing it says so and passes:
//! `make firmware-tools` installs both.

use softctl_cli::engine::{INPUT, MEASUREMENT};
use softctl_cli::robots::AnyController;
use softctl_cli::scenario::{GoalRow, ScenarioFile};
use softctl_plant::carr::{Carr, LengthScale, MUSCLES};
use softctl_plant::units::deg_to_rad;
use softctl_plant::Measured;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

const TARGET: &str = "thumbv7em-none-eabihf";

/// One image: its binary, the scenario it replays, and how many ticks.
struct Case {
    bin: &'static str,
    scenario: &'static str,
    ticks: usize,
    /// Budgets on the Cortex-M7: flash without the replay data, static RAM, stack (bytes),
    /// each the first measurement plus about 10 % (so that growth is noticed).
    budget: Budget,
}

#[derive(Clone, Copy)]
struct Budget {
    flash: usize,
    ram: usize,
    stack: usize,
}

/// A processor and the QEMU board that has it.
struct Cpu {
    name: &'static str,
    target_cpu: &'static str,
    machine: &'static str,
    qemu_cpu: &'static str,
}

const M7: Cpu = Cpu {
    name: "Cortex-M7 (FPv5, double precision)",
    target_cpu: "cortex-m7",
    machine: "mps2-an500",
    qemu_cpu: "cortex-m7",
};

const M4: Cpu = Cpu {
    name: "Cortex-M4F (FPv4, single precision: doubles in software)",
    target_cpu: "cortex-m4",
    machine: "mps2-an386",
    qemu_cpu: "cortex-m4",
};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace")
        .to_path_buf()
}

fn tools_missing() -> Option<String> {
    let qemu = Command::new("qemu-system-arm").arg("--version").output();
    if !matches!(&qemu, Ok(o) if o.status.success()) {
        return Some("qemu-system-arm is not installed".into());
    }
    let rustup = Command::new("rustup")
        .args(["target", "list", "--installed"])
        .output();
    match rustup {
        Ok(o)
            if String::from_utf8_lossy(&o.stdout)
                .lines()
                .any(|l| l == TARGET) =>
        {
            None
        }
        _ => Some(format!("the Rust target {TARGET} is not installed")),
    }
}

/// Appends `values` as little-endian `f64`s.
fn put(out: &mut Vec<u8>, values: &[f64]) {
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// A host run of `scenario`: the replay data's robot part is `config`; returns the
/// data file's bytes and the inputs the host's controller computed at each tick.
struct HostRun {
    data: Vec<u8>,
    inputs: Vec<Vec<f64>>,
}

fn load(name: &str) -> ScenarioFile {
    let path = root().join("scenarios").join(format!("{name}.toml"));
    ScenarioFile::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"))
}

fn goals(file: &ScenarioFile) -> Vec<Vec<f64>> {
    let rows = file.scenario.reference.goals_deg.as_ref().expect("steps");
    rows.iter()
        .map(|r| match r {
            GoalRow::One(v) => vec![deg_to_rad(*v)],
            GoalRow::Many(v) => v.iter().map(|d| deg_to_rad(*d)).collect(),
        })
        .collect()
}

/// Runs `file` on the host, replays its measurements through a fresh copy of its
/// controller (the same code the run stepped), and writes the header, the robot part
/// `config` makes of the run, and the measurements of the first `ticks` ticks.
fn host_run(
    file: &ScenarioFile,
    ticks: usize,
    config: impl FnOnce(&softctl_cli::RunOutput) -> Vec<f64>,
) -> HostRun {
    let options = softctl_cli::RunOptions {
        out_dir: None,
        no_log: true,
        live: None,
        keep_ticks: true,
    };
    let run = softctl_cli::run(file, &options).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        run.memory.len() >= ticks,
        "the run is {} ticks",
        run.memory.len()
    );
    let mut controller: Box<dyn AnyController> =
        softctl_cli::robots::controller(file).unwrap_or_else(|e| panic!("{e}"));
    let (ny, nu, _) = controller.sizes();
    let dt = controller.dt();
    let mut data = Vec::new();
    put(&mut data, &[dt, ticks as f64, ny as f64, nu as f64]);
    put(&mut data, &config(&run));
    let mut inputs = Vec::with_capacity(ticks);
    let mut status = vec![0.0; controller.fields().len()];
    for k in 0..ticks {
        let y = run.memory.row(MEASUREMENT, k);
        assert_eq!(y.len(), ny);
        put(&mut data, y);
        let mut u = vec![0.0; nu];
        controller.step(k as f64 * dt, y, None, &mut u, &mut status);
        // The replay is the run: the run logged these inputs (after the plant's
        // saturation, which the controllers' own limits make a no-op).
        assert_eq!(
            u,
            run.memory.row(INPUT, k),
            "tick {k}: replay differs from the run"
        );
        inputs.push(u);
    }
    HostRun { data, inputs }
}

fn grub_run(case: &Case) -> HostRun {
    let file = load(case.scenario);
    let goals = goals(&file);
    let mut config = vec![goals.len() as f64];
    config.extend(goals.iter().flatten());
    config.push(file.scenario.reference.hold_s.expect("steps"));
    config.push(file.scenario.model.inertia_kg_m2.unwrap_or(0.1));
    host_run(&file, case.ticks, |_| config)
}

fn king_louie_run(case: &Case) -> HostRun {
    let file = load(case.scenario);
    let goals = goals(&file);
    let mut config = vec![goals.len() as f64];
    config.extend(goals.iter().flatten());
    config.push(file.scenario.reference.hold_s.expect("steps"));
    // The payload is unknown to the controller: its model carries none.
    assert!(file.scenario.model.is_empty());
    config.push(0.0);
    // At rest at the first goal with the pressures that hold the loaded truth arm
    // there, where the runner starts it.
    let (x0, u0) = softctl_cli::robots::king_louie::start(&file).unwrap();
    config.extend(x0.iter());
    config.extend(u0.iter());
    host_run(&file, case.ticks, |_| config)
}

fn carr_run(case: &Case) -> HostRun {
    let file = load(case.scenario);
    let experiment = file
        .scenario
        .reference
        .experiment
        .expect("a Table 3 experiment");
    let (fx, ax, fy, ay) = experiment.waves();
    let carr = Carr::default();
    let x_op = carr
        .equilibrium(&[softctl_adapt::stacks::carr::OPERATING_VOLTAGE; MUSCLES])
        .expect("an operating point");
    let length_op = softctl_adapt::stacks::carr::scaled_lengths(
        &carr,
        &LengthScale::default(),
        &carr.measure(&x_op),
    );
    host_run(&file, case.ticks, |run| {
        // The models the run identified on the truth plant (the run reports them).
        let p = |k: usize| {
            run.metrics
                .get(&format!("single_p{k}"))
                .expect("model metrics")
        };
        let mut config = vec![ax, ay, fx, fy];
        config.extend(length_op);
        for _ in 0..MUSCLES {
            config.extend([p(1), p(2), p(3)]);
        }
        config.extend([1.0, 20.0]);
        config
    })
}

/// Builds the images of `bins` for `cpu` into `target/firmware/<cpu>`; the ELF paths.
fn build(cpu: &Cpu, bins: &[&str], data: &Path) -> Vec<PathBuf> {
    let dir = root().join("target/firmware").join(cpu.target_cpu);
    let mut cmd = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    cmd.current_dir(root().join("tests/firmware"))
        .args(["build", "--release", "--target", TARGET])
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        .env_remove("CARGO_MAKEFLAGS")
        // `make test` compiles the workspace with clippy-driver; the images are built by
        // rustc itself (clippy-driver turns MIR optimisations off, which would change
        // the instruction counts this test reports).
        .env_remove("RUSTC_WORKSPACE_WRAPPER")
        .env_remove("CLIPPY_ARGS")
        .env(
            "RUSTFLAGS",
            format!("-C link-arg=-Tlink.x -C target-cpu={}", cpu.target_cpu),
        )
        .env("CARGO_TARGET_DIR", &dir)
        .env("SOFTCTL_FIRMWARE_DATA", data);
    for b in bins {
        cmd.args(["--bin", b]);
    }
    let out = cmd.output().expect("cargo runs");
    assert!(
        out.status.success(),
        "firmware build for {} failed:\n{}",
        cpu.name,
        String::from_utf8_lossy(&out.stderr)
    );
    bins.iter()
        .map(|b| dir.join(TARGET).join("release").join(b))
        .collect()
}

/// What an image printed.
struct Report {
    calibration: (u64, u64),
    /// Instructions of each step (SysTick ticks × 40, less the clock's own reading).
    steps: Vec<u64>,
    inputs: Vec<Vec<f64>>,
    stack: usize,
    static_bytes: usize,
}

/// Instructions per SysTick tick: the MPS2 boards clock SysTick at 25 MHz and
/// `-icount shift=0` makes each instruction 1 ns.
const INSTRUCTIONS_PER_TICK: u64 = 40;

fn run_qemu(cpu: &Cpu, elf: &Path) -> Report {
    let out = Command::new("qemu-system-arm")
        .args(["-machine", cpu.machine, "-cpu", cpu.qemu_cpu, "-nographic"])
        .args(["-monitor", "none", "-serial", "none"])
        .args(["-semihosting-config", "enable=on,target=native"])
        .args(["-icount", "shift=0,align=off,sleep=off"])
        .arg("-kernel")
        .arg(elf)
        .output()
        .expect("qemu-system-arm runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.lines().any(|l| l == "done"),
        "{} on {} failed ({}):\n{}{}",
        elf.display(),
        cpu.name,
        out.status,
        text.lines().rev().take(5).collect::<Vec<_>>().join("\n"),
        String::from_utf8_lossy(&out.stderr)
    );
    let mut r = Report {
        calibration: (0, 0),
        steps: Vec::new(),
        inputs: Vec::new(),
        stack: usize::MAX,
        static_bytes: 0,
    };
    let mut overhead = 0;
    for line in text.lines() {
        let mut w = line.split_whitespace();
        let num = |s: Option<&str>| -> u64 { s.expect("a field").parse().expect("a number") };
        match w.next() {
            Some("calibration") => r.calibration = (num(w.next()), num(w.next())),
            Some("overhead") => overhead = num(w.next()),
            Some("u") => {
                let k = num(w.next()) as usize;
                assert_eq!(k, r.steps.len(), "ticks in order");
                let ticks = num(w.next()).saturating_sub(overhead);
                r.steps.push(ticks * INSTRUCTIONS_PER_TICK);
                r.inputs.push(
                    w.map(|h| f64::from_bits(u64::from_str_radix(h, 16).expect("hex")))
                        .collect(),
                );
            }
            Some("stack") => r.stack = num(w.next()) as usize,
            Some("static") => r.static_bytes = num(w.next()) as usize,
            _ => {}
        }
    }
    r
}

/// Sizes read off an ELF32 image's section headers, and its symbol names.
struct Elf {
    /// Bytes in the image's flash: code, constants and the `.data` initialisers.
    flash: usize,
    /// Bytes of static RAM: `.data`, `.bss`, `.uninit`.
    ram: usize,
    /// Symbol names and sizes (bytes).
    symbols: Vec<(String, usize)>,
}

impl Elf {
    /// The size of the function whose (mangled) name contains `part`; 0 if none.
    fn symbol_size(&self, part: &str) -> usize {
        self.symbols
            .iter()
            .filter(|(name, _)| name.contains(part))
            .map(|(_, size)| *size)
            .max()
            .unwrap_or(0)
    }
}

fn read_elf(path: &Path) -> Elf {
    let b = std::fs::read(path).expect("the image exists");
    assert_eq!(&b[..5], b"\x7fELF\x01", "an ELF32 image");
    let u16_at = |o: usize| u16::from_le_bytes([b[o], b[o + 1]]) as usize;
    let u32_at = |o: usize| u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]) as usize;
    let (shoff, shentsize, shnum) = (u32_at(0x20), u16_at(0x2E), u16_at(0x30));
    let section = |i: usize| {
        let o = shoff + i * shentsize;
        // name, type, flags, addr, offset, size, link
        (
            u32_at(o + 4),
            u32_at(o + 8),
            u32_at(o + 12),
            u32_at(o + 16),
            u32_at(o + 20),
            u32_at(o + 24),
        )
    };
    const SHT_SYMTAB: usize = 2;
    const SHT_NOBITS: usize = 8;
    const SHF_ALLOC: usize = 2;
    const RAM_START: usize = 0x2000_0000;
    let (mut flash, mut ram, mut symbols) = (0, 0, Vec::new());
    for i in 0..shnum {
        let (kind, flags, addr, offset, size, link) = section(i);
        if flags & SHF_ALLOC != 0 {
            if addr >= RAM_START {
                ram += size;
            }
            // `.data` is loaded from flash; `.bss` and `.uninit` take none.
            if kind != SHT_NOBITS {
                flash += size;
            }
        }
        if kind == SHT_SYMTAB {
            let strtab = section(link).3;
            for s in (offset..offset + size).step_by(16) {
                let name = strtab + u32_at(s);
                let end = b[name..].iter().position(|&c| c == 0).expect("a C string");
                // Elf32_Sym: name, value, size, info, other, section index.
                symbols.push((
                    String::from_utf8_lossy(&b[name..name + end]).into_owned(),
                    u32_at(s + 8),
                ));
            }
        }
    }
    Elf {
        flash,
        ram,
        symbols,
    }
}

fn percentile(sorted: &[u64], p: f64) -> u64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// The row of the report for one image, after its checks.
fn check_image(
    cpu: &Cpu,
    case: &Case,
    host: &HostRun,
    elf_path: &Path,
    budget: Option<Budget>,
) -> String {
    let elf = read_elf(elf_path);
    let report = run_qemu(cpu, elf_path);
    // The clock counts instructions: 40 000 nops are 1 000 ticks of 40.
    assert_eq!(
        report.calibration.1 * INSTRUCTIONS_PER_TICK,
        report.calibration.0,
        "{}: the instruction clock is not calibrated",
        cpu.name
    );
    assert_eq!(report.inputs.len(), case.ticks, "{}: ticks", case.bin);
    for (k, (fw, host)) in report.inputs.iter().zip(&host.inputs).enumerate() {
        let same =
            fw.len() == host.len() && fw.iter().zip(host).all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(
            same,
            "{} on {}: tick {k}: firmware {fw:?}, host {host:?}",
            case.bin, cpu.name
        );
    }
    for forbidden in [
        "__rust_alloc",
        "__rg_alloc",
        "__rust_no_alloc_shim_is_unstable",
    ] {
        assert!(
            !elf.symbols.iter().any(|(s, _)| s.contains(forbidden)),
            "{}: an allocator is linked ({forbidden})",
            case.bin
        );
    }
    // Double-precision arithmetic in software (a few comparisons are linked on
    // either FPU, for the library's float-to-integer conversions).
    let soft_float = ["__aeabi_dadd", "__aeabi_dmul", "__aeabi_ddiv"]
        .iter()
        .any(|f| elf.symbols.iter().any(|(s, _)| s == f));
    // The controller's flash: the image less what only the test needs, the replay
    // data and the clock's calibration block (40 000 two-byte `nop`s).
    let calibration = elf.symbol_size("softctl_firmware4nops");
    assert!(
        calibration >= 80_000,
        "{}: the calibration block is {calibration} B",
        case.bin
    );
    let flash = elf.flash - host.data.len() - calibration;
    if let Some(b) = budget {
        assert!(
            !soft_float,
            "{}: doubles in software on the double-precision FPU",
            case.bin
        );
        assert!(
            flash <= b.flash,
            "{}: flash {flash} B > {} B",
            case.bin,
            b.flash
        );
        assert!(
            elf.ram <= b.ram,
            "{}: RAM {} B > {} B",
            case.bin,
            elf.ram,
            b.ram
        );
        assert!(
            report.stack <= b.stack,
            "{}: stack {} B > {} B",
            case.bin,
            report.stack,
            b.stack
        );
    } else {
        assert!(
            soft_float,
            "{}: no soft-float routines on a single-precision FPU",
            case.bin
        );
    }
    assert!(
        report.static_bytes <= elf.ram,
        "the controller lives in static RAM"
    );
    let mut sorted = report.steps.clone();
    sorted.sort_unstable();
    let median = percentile(&sorted, 0.5);
    let p99 = percentile(&sorted, 0.99);
    let max = *sorted.last().expect("steps");
    let us = |n: u64| n as f64 / 480.0;
    format!(
        "| {} | {} | {} | {:.1} | {:.1} | {:.1} | {} | {} | {} | {:.0} / {:.0} |",
        case.scenario,
        cpu.name,
        case.ticks,
        flash as f64 / 1024.0,
        elf.ram as f64 / 1024.0,
        report.stack as f64 / 1024.0,
        median,
        p99,
        max,
        us(median),
        us(max),
    )
}

#[test]
fn the_firmware_replays_each_shipped_controller_bit_for_bit_within_its_budgets() {
    if let Some(why) = tools_missing() {
        eprintln!("firmware test skipped: {why} (`make firmware-tools` installs it)");
        return;
    }
    let cases = [
        Case {
            bin: "grub",
            scenario: "grub/table1_mrac_mpc",
            ticks: 1000,
            // Measured first: 182.5 KiB, 103.9 KiB, 0.5 KiB; flash without the
            // calibration block (counted until then): 113.3 KiB. With the control
            // horizon of 10 moves (from 20): 109.8 KiB, 39.8 KiB, 1.8 KiB (smaller
            // loops inlined into the step, with their temporaries). With the
            // closed-form linear term and the solver's twin rows: 121.4 KiB of flash;
            // its budget is now the Grub's goal of ≤ 128 KiB.
            budget: Budget {
                flash: 128 * 1024,
                ram: 44 * 1024,
                stack: 2 * 1024,
            },
        },
        Case {
            bin: "king_louie",
            scenario: "king_louie/steps_nominal_3lb",
            ticks: 1500,
            // Measured first: 209.1 KiB, 84.1 KiB, 24.3 KiB; flash without the
            // calibration block: 133.9 KiB, 146.1 KiB with the re-condensing tolerance.
            budget: Budget {
                flash: 160 * 1024,
                ram: 92 * 1024,
                stack: 28 * 1024,
            },
        },
        Case {
            bin: "carr",
            scenario: "carr/x_axis_mpc_single",
            ticks: 1000,
            // Measured first: 191.8 KiB, 49.0 KiB, 2.0 KiB; flash without the
            // calibration block: 114.8 KiB.
            budget: Budget {
                flash: 127 * 1024,
                ram: 54 * 1024,
                stack: 3 * 1024,
            },
        },
    ];
    let data_dir = root().join("target/firmware/data");
    std::fs::create_dir_all(&data_dir).expect("target/ is writable");
    let hosts: Vec<HostRun> = cases
        .iter()
        .map(|c| match c.bin {
            "grub" => grub_run(c),
            "king_louie" => king_louie_run(c),
            _ => carr_run(c),
        })
        .collect();
    for (c, h) in cases.iter().zip(&hosts) {
        std::fs::write(data_dir.join(format!("{}.bin", c.bin)), &h.data).expect("writable");
    }
    let m7 = build(&M7, &["grub", "king_louie", "carr"], &data_dir);
    let m4 = build(&M4, &["grub"], &data_dir);
    let mut table = String::from(
        "| scenario | processor | ticks | flash KiB | static RAM KiB | stack KiB | \
         instructions median | p99 | max | µs at 480 MHz, median / max |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    for ((case, host), elf) in cases.iter().zip(&hosts).zip(&m7) {
        let row = check_image(&M7, case, host, elf, Some(case.budget));
        writeln!(table, "{row}").expect("a String takes writes");
    }
    let row = check_image(&M4, &cases[0], &hosts[0], &m4[0], None);
    writeln!(table, "{row}").expect("a String takes writes");
    std::fs::write(root().join("target/firmware/report.md"), &table).expect("writable");
    println!("{table}");
}
