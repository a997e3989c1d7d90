//! The sixbar gait controller on a Cortex-M4F (thumbv7em-none-eabihf), run in QEMU
//! `mps2-an386`.
//!
//! It runs the unchanged `sixbar-control` controller through the whole 60 s Table 4 cycle at
//! 1 kHz against the `no_std` [`MockBank`], with the same reference loop as `sixbar gait
//! --digest` on the host ([`run_on_mock`]), and prints over semihosting:
//!
//! * `digest: fnv1a64=0x... ticks=N`: the FNV-1a digest of every commanded length of the gait
//!   ticks (the exact `f32` bit patterns, [`sixbar_control::digest`]), as `sixbar gait
//!   --digest` prints it, and sample commands;
//! * `instructions-*:` instruction counts from SysTick under QEMU's `-icount` (see [`meter`]):
//!   the controller's `tick` alone, a whole `drive` (mock read + tick + command), the loop, and
//!   the cost of one STEP;
//! * `tip-table:`: the rolling gait's [`TipTable`], derived on the host at build time
//!   (`build.rs`) and embedded as its postcard encoding, decoded and validated here
//!   ([`TipTable::from_postcard_into`]), with the instructions and the stack that takes; with the
//!   `derive-check` feature, `tip-table-derive:`: the table derived again on the target
//!   ([`TipTable::derive`]), which must encode to exactly the embedded bytes;
//! * with a rolling-gait trace embedded (`build.rs`, `SIXBAR_PIL_TRACE`): the closed-loop
//!   [`RollingGait`], unchanged, with the decoded table, fed the readings of a closed-loop host
//!   run tick by tick ([`trace`]): `rolling-digest:` (to compare with the host's),
//!   `rolling-stats:`, `rolling-event:` (every tip-over), `instructions-rolling:`,
//!   `rolling-stack:`;
//! * `stack:` stack high-water marks from stack painting (see [`stack`]);
//! * `result: ok`, then it exits QEMU with status 0. Any failure (a refused configuration, a
//!   fault, a digest that differs between the two passes, a panic, a HardFault) prints
//!   `result: FAIL ...` and exits with status 1.
//!
//! No allocator, no `std`; `unsafe` only in `meter` and `stack` (register and SP access) and in
//! the exception handler signatures cortex-m-rt requires. The only interrupt is SysTick's, and
//! only while [`Meter::long_start`] .. [`Meter::long_stop`] time the tip table's decoding or
//! derivation.
#![no_std]
#![no_main]

mod meter;
mod stack;
mod trace;

use core::fmt;
use cortex_m_rt::{ExceptionFrame, entry, exception};
use cortex_m_semihosting::{debug, hprintln};
use meter::{Calibration, Meter, Stats};
use sixbar_control::{
    CommandDigest, Controller, ControllerConfig, DecodeError, OperatorCommand, RollEvent,
    RollingGait, RollingStats, RunReport, State, TimetableGait, TipTable, run_on_mock,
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

/// The processor-in-the-loop trace of the rolling-gait check, embedded by `build.rs` from
/// `SIXBAR_PIL_TRACE` (empty without it): the readings of a closed-loop host run.
static PIL_TRACE: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/pil.trace"));

/// The rolling gait's tip table of the paper robot, derived on the host by `build.rs` and
/// encoded with [`TipTable::to_postcard`]: a constant of the robot model, so it is computed at
/// build time instead of at every boot (4.9 G instructions on this core).
static TIP_TABLE: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/tip_table.postcard"));

/// Rolling-gait events kept for the report (the run of the check has a handful).
const MAX_EVENTS: usize = 32;

/// Prints `result: FAIL <why>` and exits QEMU with a failure status.
fn fail(why: fmt::Arguments<'_>) -> ! {
    hprintln!("result: FAIL {}", why);
    exit(false)
}

/// Ends the QEMU session (semihosting `SYS_EXIT`: status 0 for `ApplicationExit`, 1 otherwise).
fn exit(ok: bool) -> ! {
    debug::exit(if ok {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    // Only reached without a semihosting host (real hardware): park the core.
    loop {
        cortex_m::asm::wfi();
    }
}

/// The reference controller: paper configuration and Table 4 (what `sixbar gait` runs).
fn controller() -> Controller<TimetableGait> {
    match Controller::new(ControllerConfig::default(), TimetableGait::paper()) {
        Ok(c) => c,
        Err(e) => fail(format_args!(
            "controller refused the paper configuration: {e}"
        )),
    }
}

/// The mock bank with the controller's stroke.
fn bank(config: &ControllerConfig) -> MockBank {
    MockBank::new(config.min_length_m, config.max_length_m)
}

/// Pass 1: the shared reference loop, recording sample commands and the instructions from the
/// end of one gait tick's callback to the start of the next (one iteration of the loop without
/// the callback: `drive`, digest, bookkeeping).
/// Not inlined, so that the controller and the bank live in the stack region measured for it.
#[inline(never)]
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
            iteration.add(meter::span(before, now), t_us);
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
#[inline(never)]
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
        tm.read.add(meter::span(t0, t1), t);
        tm.tick.add(meter::span(t1, t2), t);
        tm.command.add(meter::span(t2, t3), t);
        tm.drive.add(meter::span(t0, t3), t);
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

/// Pass 3: where a tick's instructions go. Times 1000 calls of one STEP (eq. 24, `f64`, the
/// FPU has single precision only so this is soft-float) and of the Table 4 gait's `at()` in
/// window 1 (two bars moving), with arguments the compiler cannot fold.
#[inline(never)]
fn profile_costs(meter: &Meter) -> (Stats, Stats) {
    use core::hint::black_box as bb;
    let (mut step, mut at) = (Stats::new(), Stats::new());
    let gait = TimetableGait::paper();
    for k in 0..1000u64 {
        let x_us = 2_500_000 + k;
        let t0 = meter.now();
        let v = sixbar_control::step(
            bb(x_us as f64),
            bb(0.0),
            bb(f64::from(0.18f32)),
            bb(5.0e6),
            bb(f64::from(0.26f32)),
        );
        let t1 = meter.now();
        bb(v).ok();
        step.add(meter::span(t0, t1), x_us);
        let t0 = meter.now();
        let g = bb(&gait).at(bb(x_us));
        let t1 = meter.now();
        bb(g);
        at.add(meter::span(t0, t1), x_us);
    }
    (step, at)
}

/// Decodes and validates the embedded tip table ([`TIP_TABLE`]) into `place`: what a board
/// does at boot. In place ([`TipTable::from_postcard_into`]), so the 21 KB table exists once,
/// in the caller's frame; not inlined, so that the decoder's stack is below that frame
/// (measured).
#[inline(never)]
fn load_table<'p>(place: &'p mut Option<TipTable>) -> Result<&'p TipTable, DecodeError> {
    TipTable::from_postcard_into(TIP_TABLE, place)
}

/// A postcard output that compares the bytes written with `expected` instead of storing them:
/// its result is the offset of the first difference (`None`: the same bytes, the same length).
#[cfg(feature = "derive-check")]
struct CompareWith<'a> {
    expected: &'a [u8],
    at: usize,
    first_difference: Option<usize>,
}

#[cfg(feature = "derive-check")]
impl postcard::ser_flavors::Flavor for CompareWith<'_> {
    type Output = Option<usize>;

    fn try_push(&mut self, byte: u8) -> postcard::Result<()> {
        if self.first_difference.is_none() && self.expected.get(self.at) != Some(&byte) {
            self.first_difference = Some(self.at);
        }
        self.at = self.at.saturating_add(1);
        Ok(())
    }

    fn finalize(self) -> postcard::Result<Option<usize>> {
        Ok(self
            .first_difference
            .or((self.at != self.expected.len()).then_some(self.at)))
    }
}

/// Derives the tip table of the paper robot on the target (form finding and hulls in `f64`,
/// soft-float here), timed over SysTick wraps, and requires it to be the embedded one: equal
/// as values and, compared byte by byte while it is encoded, bit for bit (`PartialEq` cannot
/// tell `0.0` from `-0.0`). This shows that the derivation gives the same bits on the host
/// (build.rs) and on the target. Fails the run otherwise; returns the SysTick counts of the
/// derivation.
#[cfg(feature = "derive-check")]
#[inline(never)]
fn derive_check(meter: &mut Meter, embedded: &TipTable) -> u64 {
    let robot = Robot::paper();
    let start = meter.long_start();
    let derived = TipTable::derive(&robot);
    let counts = meter.long_stop(start);
    let derived = match &derived {
        Ok(t) => t,
        Err(e) => fail(format_args!("TipTable::derive: {e}")),
    };
    if derived != embedded {
        fail(format_args!(
            "the tip table derived on the target differs from the embedded one"
        ));
    }
    let compare = CompareWith {
        expected: TIP_TABLE,
        at: 0,
        first_difference: None,
    };
    match postcard::serialize_with_flavor(derived, compare) {
        Ok(None) => counts,
        Ok(Some(at)) => fail(format_args!(
            "the tip table derived on the target encodes differently from the embedded one from byte {at}"
        )),
        Err(e) => fail(format_args!("encoding the derived tip table: {e}")),
    }
}

/// What the rolling replay computed.
struct RollingRun {
    replayed: trace::Replayed,
    stats: RollingStats,
    state: State,
    /// `Controller::tick` alone.
    tick: Stats,
    /// From the end of one tick to the start of the next: decoding the next readings, the
    /// digest and the checkpoint comparison.
    between: Stats,
    events: [Option<RollEvent>; MAX_EVENTS],
    n_events: usize,
}

/// Pass 4: the closed-loop rolling gait, unchanged, fed the readings of the host's closed-loop
/// run tick by tick (`trace::replay`, the loop the host generator also runs): `Start` at the
/// trace's time, then `Controller::tick` on every reading, its commands digested and compared
/// with the host's checkpoints. The controller and the gait are built as `sixbar simulate
/// --gait rolling` builds them, from the options in the trace (`trace::Scenario`).
#[inline(never)]
fn rolling_replay(meter: &Meter, table: &TipTable, tr: &trace::Trace<'_>) -> RollingRun {
    let robot = *Robot::paper().params();
    let sc = &tr.header.scenario;
    let Some(goal) = sc.goal() else {
        fail(format_args!("rolling: invalid heading"))
    };
    let gait = match RollingGait::new(table, sc.rolling_config(&robot), goal) {
        Ok(g) => g,
        Err(e) => fail(format_args!("rolling gait: {e}")),
    };
    let mut ctrl = match Controller::new(sc.controller_config(&robot), gait) {
        Ok(c) => c,
        Err(e) => fail(format_args!("rolling controller: {e}")),
    };
    if let Err(r) = ctrl.handle(tr.header.start_us, OperatorCommand::Start) {
        fail(format_args!("rolling: Start refused: {r}"));
    }
    let (mut tick, mut between) = (Stats::new(), Stats::new());
    let mut events = [None; MAX_EVENTS];
    let mut n_events = 0;
    let mut last_event: Option<RollEvent> = None;
    let mut last_end: Option<u32> = None;
    let replayed = trace::replay(tr, |now, r| {
        let t0 = meter.now();
        if let Some(e) = last_end {
            between.add(meter::span(e, t0), now);
        }
        let out = ctrl.tick(now, Ok(r));
        let t1 = meter.now();
        tick.add(meter::span(t0, t1), now);
        let e = ctrl.gait().last_event();
        if e.is_some() && e != last_event {
            last_event = e;
            if let Some(slot) = events.get_mut(n_events) {
                *slot = e;
                n_events += 1;
            }
        }
        last_end = Some(meter.now());
        out.command
    });
    match replayed {
        Ok(replayed) => RollingRun {
            replayed,
            stats: ctrl.gait().stats(),
            state: ctrl.state(),
            tick,
            between,
            events,
            n_events,
        },
        Err(e) => fail(format_args!(
            "rolling replay: {e} (after {} ticks; the target's commands are not the host's)",
            tick.n
        )),
    }
}

/// Stack depths of the table and rolling-gait checks, from the top of the stack (bytes).
#[derive(Clone, Copy, Default)]
struct RollingStacks {
    /// Decoding and validating the embedded table.
    load: usize,
    /// The replay (0 without a trace).
    replay: usize,
    /// Deriving the table on the target (0 without the `derive-check` feature).
    derive: usize,
}

/// The tip table and the rolling-gait check: decodes and validates the embedded table (what a
/// board does at boot); replays the embedded trace with it and compares with the host (when a
/// trace is embedded); derives the table on the target and compares it with the embedded one
/// (with the `derive-check` feature); prints the figures. Not inlined: the table lives in its
/// frame, not in `main`'s.
#[inline(never)]
fn rolling_check(meter: &mut Meter, cal: &Calibration) -> RollingStacks {
    let here = stack::top().saturating_sub(stack::sp());
    let mut place = None;
    let mark = stack::Mark::paint();
    let start = meter.long_start();
    let loaded = load_table(&mut place);
    let counts = meter.long_stop(start);
    let load_stack = mark.depth();
    let table = match loaded {
        Ok(t) => t,
        Err(e) => fail(format_args!("embedded tip table refused: {e}")),
    };
    let mut stacks = RollingStacks {
        load: here + load_stack,
        ..RollingStacks::default()
    };
    hprintln!(
        "tip-table: {} bytes embedded (postcard, derived on the host by build.rs), decoded and validated in {} instructions ({} SysTick counts); TipTable {} bytes",
        TIP_TABLE.len(),
        cal.instructions(counts),
        counts,
        core::mem::size_of::<TipTable>()
    );
    hprintln!(
        "tip-table-stack: {} bytes from the top of the stack to the frame holding the table, decoding {} bytes below it",
        here,
        load_stack
    );
    if PIL_TRACE.is_empty() {
        hprintln!(
            "rolling: no trace embedded (build with SIXBAR_PIL_TRACE, see scripts/check-embedded.sh)"
        );
    } else {
        let replay_stack = rolling(meter, cal, table);
        stacks.replay = here + replay_stack;
    }
    #[cfg(feature = "derive-check")]
    {
        let (counts, derive_stack) = stack::measure(|| derive_check(meter, table));
        hprintln!(
            "tip-table-derive: TipTable::derive(paper robot) on the target {} instructions ({} SysTick counts), {} bytes of stack below the table's frame; equal to the embedded table, bit for bit ({} bytes)",
            cal.instructions(counts),
            counts,
            derive_stack,
            TIP_TABLE.len()
        );
        stacks.derive = here + derive_stack;
    }
    #[cfg(not(feature = "derive-check"))]
    hprintln!("tip-table-derive: not checked on the target (build with --features derive-check)");
    stacks
}

/// The rolling-gait replay of the embedded trace with `table`: parses the trace, replays it,
/// compares with the host, prints the figures. Returns the replay's stack below the caller's
/// frame. Inlined, so that its locals are in the frame holding the table.
#[inline(always)]
fn rolling(meter: &Meter, cal: &Calibration, table: &TipTable) -> usize {
    let tr = match trace::Trace::parse(PIL_TRACE) {
        Ok(t) => t,
        Err(e) => fail(format_args!("rolling trace: {e}")),
    };
    let sc = &tr.header.scenario;
    hprintln!(
        "rolling-trace: {} bytes, {} ticks from Start at {} us ({} body bytes, {} checkpoints), heading {} deg, window {} us, early retraction {}, overlap {}, period {} us",
        PIL_TRACE.len(),
        tr.header.ticks,
        tr.header.start_us,
        tr.body_len(),
        tr.checkpoints(),
        sc.heading_deg,
        sc.window_us,
        sc.early_retract,
        sc.overlap,
        sc.period_us
    );
    let (run, replay_stack) = stack::measure(|| rolling_replay(meter, table, &tr));
    hprintln!(
        "rolling-stack: replay {} bytes below the frame holding the tip table",
        replay_stack
    );
    for e in run.events.iter().take(run.n_events).flatten() {
        hprintln!("rolling-event: {}", trace::EventLine(e));
    }
    let st = &run.stats;
    hprintln!(
        "rolling-stats: actions={} confirmed={} unexpected={} missed={} early-retractions={} overlaps={}",
        st.actions,
        st.confirmed,
        st.unexpected,
        st.missed,
        st.early_retractions,
        st.overlaps
    );
    hprintln!("rolling-state: {:?}", run.state);
    hprintln!(
        "rolling-digest: fnv1a64={:#018x} ticks={}",
        run.replayed.digest.digest(),
        run.replayed.ticks
    );
    hprintln!(
        "instructions-rolling: tick {} | decode+digest {}",
        Per(&run.tick, cal),
        Per(&run.between, cal)
    );
    hprintln!(
        "rolling-sizes: TipTable {} bytes, Controller<RollingGait> {} bytes",
        core::mem::size_of::<TipTable>(),
        core::mem::size_of::<Controller<RollingGait<'_>>>()
    );
    if run.replayed.digest.digest() != tr.header.expected.digest
        || run.replayed.ticks != u64::from(tr.header.ticks)
    {
        fail(format_args!(
            "rolling digest {:#018x} ({} ticks) differs from the host's {:#018x} ({} ticks)",
            run.replayed.digest.digest(),
            run.replayed.ticks,
            tr.header.expected.digest,
            tr.header.ticks
        ));
    }
    if run.stats != tr.header.expected.stats {
        fail(format_args!("rolling gait counters differ from the host's"));
    }
    if matches!(run.state, State::Fault(_)) {
        fail(format_args!("rolling controller ended in {:?}", run.state));
    }
    replay_stack
}

/// `name mean M min A max B` in instructions.
struct Per<'a>(&'a Stats, &'a Calibration);

impl fmt::Display for Per<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (s, c) = (self.0, self.1);
        let mean = s.mean_instructions_x10(c);
        write!(
            f,
            "mean {}.{} min {} max {} (at t={} us)",
            mean / 10,
            mean % 10,
            c.instructions(u64::from(s.min)),
            c.instructions(u64::from(s.max)),
            s.max_at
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

/// The controller's stroke is the model's (Table 3 / section 3), and the model (nalgebra, libm)
/// runs here too: bar and string lengths in the Table 2 pose.
#[inline(never)]
fn model_check() {
    let robot = Robot::paper();
    let cfg = ControllerConfig::default();
    let rp = robot.params();
    if rp.bar_length_m as f32 != cfg.min_length_m || rp.bar_max_length_m as f32 != cfg.max_length_m
    {
        fail(format_args!(
            "controller stroke differs from the robot model"
        ));
    }
    let bars = robot.bar_lengths_m();
    let strings = robot.string_lengths_m();
    hprintln!(
        "model: L1 {} m, S1 {} m (Table 2 pose)",
        bars[0],
        strings[0]
    );
}

/// The FPU is on (cortex-m-rt's reset handler grants CP10/CP11 full access for `eabihf`) and in
/// the IEEE mode the bit-identity argument relies on: round to nearest, no flush-to-zero, no
/// default-NaN (docs/embedded.md).
fn check_fpu(scb: &cortex_m::peripheral::SCB) {
    let cpacr = scb.cpacr.read();
    let fpscr = cortex_m::register::fpscr::read();
    if (cpacr >> 20) & 0b1111 != 0b1111 {
        fail(format_args!("FPU not enabled: CPACR {cpacr:#010x}"));
    }
    if !fpscr.rmode().is_nearest() || fpscr.fz() || fpscr.dn() {
        fail(format_args!(
            "FPU not in IEEE mode: FPSCR {:#010x}",
            fpscr.bits()
        ));
    }
    hprintln!(
        "fpu: CPACR {:#010x} (CP10/CP11 full access), FPSCR {:#010x} (round to nearest, no flush-to-zero, no default NaN)",
        cpacr,
        fpscr.bits()
    );
}

#[entry]
fn main() -> ! {
    let Some(p) = cortex_m::Peripherals::take() else {
        fail(format_args!("peripherals taken twice"))
    };
    hprintln!("sixbar-firmware: Cortex-M4F thumbv7em-none-eabihf, QEMU mps2-an386");
    check_fpu(&p.SCB);
    let mut meter = Meter::new(p.SYST);

    let ((), model_stack) = stack::measure(model_check);
    let cal = meter.calibrate();
    if !cal.is_valid() {
        fail(format_args!(
            "SysTick did not count (run QEMU with -icount)"
        ));
    }
    let ipc = cal.instructions_per_count_x1000();
    hprintln!(
        "calibration: {} instructions = {} SysTick counts ({}.{:03} instructions/count)",
        cal.instructions,
        cal.counts,
        ipc / 1000,
        ipc % 1000
    );

    // Pass 1: the reference run, with its stack depth.
    let mut samples = [None; SAMPLE_TIMES_US.len()];
    let mut iteration = Stats::new();
    let frame_sp = stack::sp();
    let (report, run_stack) =
        stack::measure(|| reference_run(&meter, &mut samples, &mut iteration));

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
    hprintln!(
        "digest: fnv1a64={:#018x} ticks={}",
        report.digest.digest(),
        report.digest.count()
    );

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
    hprintln!(
        "instructions-per-tick: tick {} | drive {}",
        Per(&tm.tick, &cal),
        Per(&tm.drive, &cal)
    );
    hprintln!(
        "instructions-mock: read {} | command {}",
        Per(&tm.read, &cal),
        Per(&tm.command, &cal)
    );
    hprintln!(
        "instructions-loop: {} (run_on_mock iteration: drive, digest, bookkeeping)",
        Per(&iteration, &cal)
    );
    let (step, at) = profile_costs(&meter);
    hprintln!(
        "instructions-profile: step() {} | TimetableGait::at() with 2 bars moving {}",
        Per(&step, &cal),
        Per(&at, &cal)
    );
    hprintln!(
        "state: Controller<TimetableGait> {} bytes, MockBank {} bytes",
        core::mem::size_of::<Controller<TimetableGait>>(),
        core::mem::size_of::<MockBank>()
    );
    let rs = rolling_check(&mut meter, &cal);
    // Each measurement repaints below main's frame; the worst case since reset is the deepest
    // of them on top of main's frame, or what the last scan (timed pass and output) saw.
    let main_frame = stack::top().saturating_sub(frame_sp);
    let boot = (main_frame + model_stack.max(run_stack))
        .max(rs.load)
        .max(rs.replay);
    let worst = boot
        .max(rs.derive)
        .max(stack::top().saturating_sub(stack::lowest_used()));
    hprintln!(
        "stack: reference run {} bytes (controller and mock bank included), model check {} bytes, tip table decoding {} bytes, rolling replay {} bytes and target derive {} bytes (these three from the top of the stack, the tip table included), main frame {} bytes, worst without the derive check {} bytes, worst since reset {} bytes (of {} bytes)",
        run_stack,
        model_stack,
        rs.load,
        rs.replay,
        rs.derive,
        main_frame,
        boot,
        worst,
        stack::top() - stack::limit()
    );
    #[cfg(feature = "inject-panic")]
    {
        // An index the compiler cannot check at build time: 60002 ticks into a 6-element array.
        let i = report.ticks as usize;
        hprintln!(
            "inject-panic: indexing sample {} of {}",
            i,
            SAMPLE_TIMES_US.len()
        );
        let _ = core::hint::black_box(SAMPLE_TIMES_US)[core::hint::black_box(i)];
    }
    if cfg!(feature = "inject-hardfault") {
        hprintln!("inject-hardfault: executing an undefined instruction");
        cortex_m::asm::udf();
    }
    hprintln!("result: ok");
    exit(true)
}

#[exception]
fn SysTick() {
    meter::on_wrap();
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
