//! What every softctl firmware image shares: the replay data a host run wrote, the
//! instruction clock, the stack high-water mark, and the report printed through
//! semihosting.
//!
//! An image replays a host run of a shipped scenario: the measurements the controller
//! saw on the host are embedded at build time (`build.rs`), the image steps the same
//! `no_std` controller stack of `softctl-adapt` on them, and prints every input it
//! computes as the bit pattern of each `f64`, so the host can compare them bit for bit.
//!
//! Report lines (one per line on the semihosting stdout):
//! ```text
//! calibration <instructions> <systick ticks>     a block of known length, timed
//! overhead <systick ticks>                       the clock read around nothing
//! u <tick> <systick ticks> <hex f64> …           one control step: its cost and inputs
//! stack <bytes>                                  deepest stack use of all the steps
//! static <bytes>                                 the controller's own storage
//! done
//! ```
//! Costs are SysTick ticks on the processor clock. QEMU's MPS2 boards clock SysTick at
//! 25 MHz, and under `-icount shift=0` each instruction advances virtual time by 1 ns,
//! so one tick is 40 instructions; the calibration line checks that on every run.

#![no_std]

use core::fmt::Write;
use cortex_m::peripheral::{syst::SystClkSource, SYST};
use cortex_m_semihosting::{debug, hio};
use nalgebra::SVector;
use softctl_adapt::{Controller, Reference};

/// Replay data: little-endian `f64`s, read in order.
pub struct Data {
    bytes: &'static [u8],
    at: usize,
}

impl Data {
    /// Reads `bytes` from the start.
    pub const fn new(bytes: &'static [u8]) -> Self {
        Data { bytes, at: 0 }
    }

    /// The next value; a replay file that ends early stops the image with a message.
    pub fn value(&mut self) -> f64 {
        let Some(chunk) = self.bytes.get(self.at..self.at + 8) else {
            fail(format_args!("replay data ends at byte {}", self.at));
        };
        self.at += 8;
        let mut b = [0u8; 8];
        b.copy_from_slice(chunk);
        f64::from_le_bytes(b)
    }

    /// The next value as a count.
    pub fn count(&mut self) -> usize {
        let v = self.value();
        if !(0.0..1e9).contains(&v) || (v as u64) as f64 != v {
            fail(format_args!(
                "replay data: {:#018x} is not a count",
                v.to_bits()
            ));
        }
        v as usize
    }

    /// The next `N` values.
    pub fn array<const N: usize>(&mut self) -> [f64; N] {
        core::array::from_fn(|_| self.value())
    }

    /// Values left.
    pub fn remaining(&self) -> usize {
        (self.bytes.len() - self.at) / 8
    }
}

/// SysTick as a free-running 24-bit down counter on the processor clock.
pub struct Clock {
    syst: SYST,
}

/// Largest SysTick count: a step must take fewer ticks than this (0.67 s at 25 MHz).
const WRAP: u32 = 0x00FF_FFFF;

impl Clock {
    /// Starts SysTick counting down from its largest value, wrapping, no interrupt.
    pub fn start(mut syst: SYST) -> Self {
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(WRAP);
        syst.clear_current();
        syst.disable_interrupt();
        syst.enable_counter();
        Clock { syst }
    }

    /// The counter now.
    #[inline(always)]
    pub fn now(&self) -> u32 {
        let _ = &self.syst;
        SYST::get_current()
    }

    /// Ticks from `start` (an earlier [`Clock::now`]) to now.
    #[inline(always)]
    pub fn since(&self, start: u32) -> u32 {
        start.wrapping_sub(self.now()) & WRAP
    }
}

/// Instructions in the calibration block.
pub const CALIBRATION_INSTRUCTIONS: u32 = 40_000;

/// Times a block of [`CALIBRATION_INSTRUCTIONS`] `nop`s and the clock read alone, and
/// prints both (`calibration`, `overhead` lines).
pub fn calibrate(clock: &Clock) {
    let start = clock.now();
    let overhead = clock.since(start);
    let start = clock.now();
    nops();
    let ticks = clock.since(start);
    line(format_args!(
        "calibration {CALIBRATION_INSTRUCTIONS} {ticks}"
    ));
    line(format_args!("overhead {overhead}"));
}

/// The calibration block, in a function of its own: the assembler expands `.rept` to
/// 80 KB of code that the compiler's size estimate of the asm does not see, so a
/// constant pool of a function this block were inlined into could end out of reach.
#[inline(never)]
fn nops() {
    // SAFETY: `nop`s touch no register and no memory.
    unsafe {
        core::arch::asm!(
            ".rept 40000",
            "nop",
            ".endr",
            options(nomem, nostack, preserves_flags)
        );
    }
}

/// Word painted below the stack pointer before the steps run.
const PAINT: u32 = 0x5AFE_C0DE;

extern "C" {
    /// End of the statics (`.bss`/`.uninit`), from cortex-m-rt's linker script: the
    /// stack may grow down to here.
    static mut __sheap: u32;
}

/// Free stack between the end of the statics and the current stack pointer, painted
/// by [`Stack::paint`] and measured by [`Stack::high_water`].
pub struct Stack {
    bottom: usize,
    top: usize,
}

impl Stack {
    /// Paints the free stack (all but the 64 bytes just below the stack pointer).
    #[inline(never)]
    pub fn paint() -> Self {
        let bottom = core::ptr::addr_of_mut!(__sheap) as usize;
        let top = (cortex_m::register::msp::read() as usize - 64) & !3;
        let mut p = bottom;
        while p < top {
            // SAFETY: [bottom, top) lies between the statics and the live stack frames:
            // no object lives there.
            unsafe { core::ptr::write_volatile(p as *mut u32, PAINT) };
            p += 4;
        }
        Stack { bottom, top }
    }

    /// Bytes of the painted stack that were written since [`Stack::paint`]: the
    /// deepest point the stack reached below the painter's frame.
    pub fn high_water(&self) -> usize {
        let mut p = self.bottom;
        // SAFETY: as in `paint`; the region is only read.
        while p < self.top && unsafe { core::ptr::read_volatile(p as *const u32) } == PAINT {
            p += 4;
        }
        self.top - p
    }
}

/// Prints one report line.
pub fn line(args: core::fmt::Arguments) {
    if let Ok(mut out) = hio::hstdout() {
        let _ = out.write_fmt(args);
        let _ = out.write_str("\n");
    }
}

/// Prints a `u` line: the tick, its cost and each input's bit pattern.
pub fn step_line(tick: usize, ticks: u32, u: &[f64]) {
    if let Ok(mut out) = hio::hstdout() {
        let _ = write!(out, "u {tick} {ticks}");
        for v in u {
            let _ = write!(out, " {:016x}", v.to_bits());
        }
        let _ = out.write_str("\n");
    }
}

/// A replay's start: the clock running and calibrated, and the header `[dt, ticks, NY,
/// NU]` read, its sizes checked against the controller's.
pub struct Replay {
    /// The instruction clock.
    pub clock: Clock,
    /// The replay data after the header: the controller's configuration, then the
    /// measurements.
    pub data: Data,
    /// Control sample time, s.
    pub dt: f64,
    /// Ticks to replay.
    pub ticks: usize,
}

impl Replay {
    /// Starts SysTick, prints the calibration and reads the header of `bytes`, a
    /// `robot` run with `ny` measurements and `nu` inputs.
    pub fn begin(bytes: &'static [u8], robot: &str, ny: usize, nu: usize) -> Self {
        let peripherals =
            cortex_m::Peripherals::take().unwrap_or_else(|| fail(format_args!("no peripherals")));
        let clock = Clock::start(peripherals.SYST);
        calibrate(&clock);
        let mut data = Data::new(bytes);
        let dt = data.value();
        let ticks = data.count();
        if (data.count(), data.count()) != (ny, nu) {
            fail(format_args!("replay data is not a {robot} run"));
        }
        Replay {
            clock,
            data,
            dt,
            ticks,
        }
    }

    /// A list of at most `MAX` rows of `NR` goals (its length first), copied into
    /// fixed storage: the rows and how many.
    pub fn goals<const NR: usize, const MAX: usize>(&mut self) -> ([[f64; NR]; MAX], usize) {
        let n = self.data.count();
        if n == 0 || n > MAX {
            fail(format_args!("{n} goal rows (1–{MAX})"));
        }
        let mut goals = [[0.0; NR]; MAX];
        for g in goals.iter_mut().take(n) {
            *g = self.data.array::<NR>();
        }
        (goals, n)
    }

    /// Steps `controller` on the measurements that follow (stack painted first),
    /// prints each step's cost and inputs, and finishes: `static_bytes` is the
    /// controller's own storage.
    pub fn run<C, const NY: usize, const NU: usize, const NR: usize>(
        mut self,
        controller: &mut C,
        reference: &dyn Reference<NR>,
        static_bytes: usize,
    ) -> !
    where
        C: Controller<NY, NU, NR>,
    {
        if self.data.remaining() != self.ticks * NY {
            fail(format_args!(
                "replay data holds {} values for {} ticks",
                self.data.remaining(),
                self.ticks
            ));
        }
        let painted = Stack::paint();
        for k in 0..self.ticks {
            let y = SVector::<f64, NY>::from(self.data.array::<NY>());
            let t = k as f64 * self.dt;
            let start = self.clock.now();
            let (u, _status) = controller.step(t, &y, reference);
            let cost = self.clock.since(start);
            step_line(k, cost, u.as_slice());
        }
        finish(&painted, static_bytes)
    }
}

/// Prints `stack`, `static` and `done`, then ends QEMU with success.
pub fn finish(stack: &Stack, static_bytes: usize) -> ! {
    line(format_args!("stack {}", stack.high_water()));
    line(format_args!("static {static_bytes}"));
    line(format_args!("done"));
    debug::exit(debug::EXIT_SUCCESS);
    loop {
        cortex_m::asm::bkpt();
    }
}

/// Prints `error <message>` and ends QEMU with failure.
pub fn fail(args: core::fmt::Arguments) -> ! {
    if let Ok(mut out) = hio::hstdout() {
        let _ = out.write_str("error ");
        let _ = out.write_fmt(args);
        let _ = out.write_str("\n");
    }
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::bkpt();
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    fail(format_args!("panic: {info}"))
}
