//! The sixbar gait controller on a Cortex-M4F (thumbv7em-none-eabihf), run in QEMU
//! `mps2-an386`.
//!
//! It runs the unchanged `sixbar-control` controller through the whole 60 s Table 4 cycle at
//! 1 kHz against the `no_std` [`MockBank`], with the same reference loop as `sixbar gait
//! --digest` on the host ([`run_on_mock`]), and prints over semihosting:
//!
//! * `digest: fnv1a64=0x... ticks=N`: the FNV-1a digest of every commanded length of the gait ticks (the exact
//!   `f32` bit patterns, [`sixbar_control::digest`]), and sample commands;
//! * `instructions-per-tick:` from SysTick under QEMU's `-icount` (see [`meter`]), for the
//!   controller's `tick` alone and for a whole `drive` (mock read + tick + command);
//! * `stack:` the stack high-water mark from stack painting (see [`stack`]);
//! * `result: ok`, then it exits QEMU with status 0. Any failure (a refused configuration, a
//!   fault, a digest that differs between the two passes, a panic, a HardFault) prints
//!   `result: FAIL ...` and exits with status 1.
//!
//! No allocator, no `std`; `unsafe` only in the two tiny hardware modules.
#![no_std]
#![no_main]

mod meter;
mod stack;

use core::fmt;
use cortex_m_rt::{ExceptionFrame, entry, exception};
use cortex_m_semihosting::{debug, hprintln};
use meter::{Calibration, Meter, Stats};
use sixbar_control::{
    CommandDigest, Controller, ControllerConfig, RunReport, State, TimetableGait, run_on_mock,
};
use sixbar_hal::mock::MockBank;
use sixbar_hal::{ActuatorBank, BankCommand, Error as _};
use sixbar_model::Robot;

/// Control period: 1 kHz, as `sixbar gait --dt 0.001` (the default).
const PERIOD_US: u64 = 1_000;
/// Tick budget of one run: the 60 s gait plus homing and stopping, with a wide margin.
const MAX_TICKS: u64 = 120_000;
/// Gait times at which the command is printed (microseconds): start, mid and end of window 1,
/// mid window 2, mid window 12, end.
const SAMPLE_TIMES_US: [u64; 6] = [0, 2_500_000, 5_000_000, 7_500_000, 57_500_000, 60_000_000];

/// Prints `result: FAIL <why>` and exits QEMU with a failure status.
fn fail(why: fmt::Arguments<'_>) -> ! {
    hprintln!("result: FAIL {}", why);
    exit(false)
}

/// Ends the QEMU session (semihosting `SYS_EXIT`: status 0 for `ApplicationExit`, 1 otherwise).
fn exit(ok: bool) -> ! {
    debug::exit(if ok { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    // Only reached when no debugger/semihosting host is attached.
    loop {
        cortex_m::asm::bkpt();
    }
}

/// The reference controller: paper configuration and Table 4 (what `sixbar gait` runs).
fn controller() -> Controller<TimetableGait> {
    match Controller::new(ControllerConfig::default(), TimetableGait::paper()) {
        Ok(c) => c,
        Err(e) => fail(format_args!("controller refused the paper configuration: {e}")),
    }
}

/// The mock bank with the controller's stroke.
fn bank(config: &ControllerConfig) -> MockBank {
    MockBank::new(config.min_length_m, config.max_length_m)
}

/// Pass 1: the shared reference loop, recording sample commands and the instructions from one
/// gait tick's callback to the next (a whole iteration of the loop: `drive`, digest, callback).
fn reference_run(
    meter: &Meter,
    samples: &mut [Option<BankCommand>; SAMPLE_TIMES_US.len()],
    iteration: &mut Stats,
) -> RunReport {
    let mut ctrl = controller();
    let mut bank = bank(ctrl.config());
    let mut last: Option<u32> = None;
    let result = run_on_mock(&mut ctrl, &mut bank, PERIOD_US, MAX_TICKS, |t_us, cmd| {
        let now = meter.now();
        if let Some(before) = last {
            iteration.add(meter::span(before, now));
        }
        if let Some(i) = SAMPLE_TIMES_US.iter().position(|&s| s == t_us)
            && let Some(slot) = samples.get_mut(i)
        {
            *slot = Some(*cmd);
        }
        last = Some(meter.now());
    });
    match result {
        Ok(r) => r,
        Err(e) => fail(format_args!("reference run: {e}")),
    }
}

/// Instruction counts of one pass, in SysTick counts.
struct Timing {
    read: Stats,
    tick: Stats,
    command: Stats,
    drive: Stats,
    digest: CommandDigest,
    ticks: u64,
}

/// Pass 2: the same loop as [`run_on_mock`] with [`sixbar_control::drive`] taken apart into
/// its three calls (`read`, `tick`, `command`) so each can be timed. Its digest must equal the
/// reference run's, which shows the instrumented loop is the same computation.
fn timed_run(meter: &Meter) -> Timing {
    let mut ctrl = controller();
    let mut bank = bank(ctrl.config());
    if let Err(r) = ctrl.handle(0, sixbar_control::OperatorCommand::Start) {
        fail(format_args!("timed run: {r}"));
    }
    let mut tm = Timing {
        read: Stats::new(),
        tick: Stats::new(),
        command: Stats::new(),
        drive: Stats::new(),
        digest: CommandDigest::new(),
        ticks: 0,
    };
    let mut t: u64 = 0;
    while tm.ticks < MAX_TICKS {
        bank.now_us = t;
        // drive(): read, tick, command (sent only when valid; a refusal is reported back)
        let t0 = meter.now();
        let readings = bank.read().map_err(|e| e.kind());
        let t1 = meter.now();
        let mut out = ctrl.tick(t, readings.as_ref().map_err(|k| *k));
        let t2 = meter.now();
        if out.command_valid
            && let Err(e) = bank.command(&out.command)
        {
            ctrl.command_failed(t, e.kind());
            out.state = ctrl.state();
        }
        let t3 = meter.now();
        tm.read.add(meter::span(t0, t1));
        tm.tick.add(meter::span(t1, t2));
        tm.command.add(meter::span(t2, t3));
        tm.drive.add(meter::span(t0, t3));
        tm.ticks += 1;
        if out.gait_time_us.is_some() {
            tm.digest.push(&out.command);
        }
        match out.state {
            State::Fault(reason) => fail(format_args!("timed run: fault at {t} us: {reason}")),
            State::Ready if tm.digest.count() > 0 => return tm,
            _ => {}
        }
        t = t.saturating_add(PERIOD_US);
    }
    fail(format_args!("timed run: not Ready after {MAX_TICKS} ticks"))
}

/// `name mean M min A max B` in instructions.
struct Per<'a>(&'a Stats, &'a Calibration);

impl fmt::Display for Per<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (s, c) = (self.0, self.1);
        let mean = s.mean_instructions_x10(c);
        write!(
            f,
            "mean {}.{} min {} max {}",
            mean / 10,
            mean % 10,
            c.instructions(u64::from(s.min)),
            c.instructions(u64::from(s.max))
        )
    }
}

/// The six lengths as decimal and as `f32` bit patterns.
struct Lengths<'a>(&'a [f32; 6]);

impl fmt::Display for Lengths<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, l) in self.0.iter().enumerate() {
            write!(f, "{}{}", if i == 0 { "" } else { " " }, l)?;
        }
        f.write_str(" bits")?;
        for l in self.0 {
            write!(f, " {:08x}", l.to_bits())?;
        }
        Ok(())
    }
}

#[entry]
fn main() -> ! {
    let Some(p) = cortex_m::Peripherals::take() else { fail(format_args!("peripherals taken twice")) };
    let mut meter = Meter::new(p.SYST);
    hprintln!("sixbar-firmware: Cortex-M4F thumbv7em-none-eabihf, QEMU mps2-an386, FPU on");

    // The controller's stroke is the model's (Table 3 / section 3), and the model runs here.
    let robot = Robot::paper();
    let cfg = ControllerConfig::default();
    let rp = robot.params();
    if rp.bar_length_m as f32 != cfg.min_length_m || rp.bar_max_length_m as f32 != cfg.max_length_m {
        fail(format_args!("controller stroke differs from the robot model"));
    }
    let bars = robot.bar_lengths_m();
    let strings = robot.string_lengths_m();
    hprintln!("model: L1 {} m, S1 {} m (Table 2 pose)", bars[0], strings[0]);

    let cal = meter.calibrate();
    if !cal.is_valid() {
        fail(format_args!("SysTick did not count (run QEMU with -icount)"));
    }
    let ipc = cal.instructions_per_count_x1000();
    hprintln!(
        "calibration: {} instructions = {} SysTick counts ({}.{:03} instructions/count)",
        cal.instructions,
        cal.counts,
        ipc / 1000,
        ipc % 1000
    );

    // Pass 1: stack depth of the reference run, relative to this frame.
    let frame_sp = stack::sp();
    stack::repaint_below_sp();
    let mut samples = [None; SAMPLE_TIMES_US.len()];
    let mut iteration = Stats::new();
    let report = reference_run(&meter, &mut samples, &mut iteration);
    let run_stack = frame_sp.saturating_sub(stack::lowest_used());

    if report.state != State::Ready {
        fail(format_args!("reference run ended in {:?}", report.state));
    }
    hprintln!(
        "run: {} ticks, {} gait ticks, end {} us, rate-limited ticks {}, stroke-limited ticks {}",
        report.ticks,
        report.digest.count(),
        report.end_us,
        report.rate_limited_ticks,
        report.stroke_limited_ticks
    );
    for (t_us, s) in SAMPLE_TIMES_US.iter().zip(samples.iter()) {
        match s {
            Some(c) => hprintln!("sample: t={} us L={}", t_us, Lengths(&c.target_length_m)),
            None => fail(format_args!("no gait tick at {t_us} us")),
        }
    }
    // the same text as `sixbar gait --digest` prints on the host
    hprintln!("digest: fnv1a64={:#018x} ticks={}", report.digest.digest(), report.digest.count());

    // Pass 2: per-call instruction counts; must compute exactly the same commands.
    let tm = timed_run(&meter);
    if tm.digest != report.digest || tm.ticks != report.ticks {
        fail(format_args!(
            "timed pass differs: digest {:#018x} ({} ticks) vs {:#018x} ({} ticks)",
            tm.digest.digest(),
            tm.ticks,
            report.digest.digest(),
            report.ticks
        ));
    }
    hprintln!("instructions-per-tick: tick {} | drive {}", Per(&tm.tick, &cal), Per(&tm.drive, &cal));
    hprintln!("instructions-mock: read {} | command {}", Per(&tm.read, &cal), Per(&tm.command, &cal));
    hprintln!("instructions-loop: {} (reference loop, callback to callback)", Per(&iteration, &cal));
    let total_stack = stack::top().saturating_sub(stack::lowest_used());
    hprintln!(
        "stack: {} bytes worst since reset (incl. semihosting output), {} bytes for the reference run below main's frame; {} bytes available",
        total_stack,
        run_stack,
        stack::top() - stack::limit()
    );
    hprintln!("result: ok");
    exit(true)
}

#[exception]
unsafe fn HardFault(ef: &ExceptionFrame) -> ! {
    hprintln!("result: FAIL HardFault at pc {:#010x}", ef.pc());
    exit(false)
}

#[exception]
unsafe fn DefaultHandler(irqn: i16) {
    hprintln!("result: FAIL unexpected exception/interrupt {}", irqn);
    exit(false)
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    hprintln!("result: FAIL panic: {}", info);
    exit(false)
}
