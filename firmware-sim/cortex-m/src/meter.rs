//! Instruction counting with SysTick under QEMU's `-icount`.
//!
//! QEMU does not emulate the DWT cycle counter. With `-icount shift=S` every guest instruction
//! advances the virtual clock by exactly 2^S ns, and SysTick on the processor clock
//! (`CLKSOURCE = 1`) counts that virtual clock at the board's 25 MHz: 2^S / 40 counts per
//! instruction. `S = 0` gives one count per 40 instructions, too coarse for a single control
//! tick; `scripts/check-embedded.sh` uses `S = 6` (1.6 counts per instruction, so a span is
//! resolved to better than one instruction). [`Meter::calibrate`] measures the ratio at boot
//! with a loop of known length, so the figures are right for any `S` and board clock. On real
//! silicon SysTick counts core clock cycles; use the raw counts there, as the calibration loop
//! then measures cycles per instruction of that loop, not of the controller.

use core::arch::asm;
use core::sync::atomic::{AtomicU32, Ordering};
use cortex_m::peripheral::{SCB, SYST, syst::SystClkSource};

/// SysTick is a 24-bit down-counter.
const MASK: u32 = 0x00FF_FFFF;

/// Loop iterations of the calibration run (two instructions each: `subs`, `bne`): 2 M
/// instructions, 3.2 M counts at `S = 6`, well inside one 24-bit wrap.
const CALIBRATION_ITERATIONS: u32 = 1_000_000;

/// SysTick wraps counted by the SysTick exception between [`Meter::long_start`] and
/// [`Meter::long_stop`].
static WRAPS: AtomicU32 = AtomicU32::new(0);

/// Called by the SysTick exception handler: one more wrap of the 24-bit counter.
pub fn on_wrap() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

/// Counts from `earlier` to `later`, two [`Meter::now`] readings less than one wrap apart.
#[inline(always)]
pub fn span(earlier: u32, later: u32) -> u32 {
    earlier.wrapping_sub(later) & MASK
}

/// A free-running SysTick used as a stopwatch (no interrupt).
pub struct Meter {
    /// Owned, so that nothing else reconfigures the counter.
    syst: SYST,
}

/// Result of [`Meter::calibrate`].
pub struct Calibration {
    /// SysTick counts elapsed over the calibration loop.
    pub counts: u32,
    /// Instructions the calibration loop executed.
    pub instructions: u32,
}

impl Calibration {
    /// Whether the counter ran at all (it does not without `-icount` on some QEMU builds, and a
    /// zero ratio would make every figure zero).
    pub fn is_valid(&self) -> bool {
        self.counts > 0
    }

    /// Converts SysTick counts to instructions, rounded to nearest.
    pub fn instructions(&self, counts: u64) -> u64 {
        if self.counts == 0 {
            return 0;
        }
        let (i, c) = (u64::from(self.instructions), u64::from(self.counts));
        (counts * i + c / 2) / c
    }

    /// Instructions per count x1000 (for printing without float formatting).
    pub fn instructions_per_count_x1000(&self) -> u64 {
        self.instructions(1000)
    }
}

impl Meter {
    /// Starts SysTick free-running on the processor clock with the full 24-bit reload.
    pub fn new(mut syst: SYST) -> Self {
        syst.disable_interrupt();
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(MASK);
        syst.clear_current();
        syst.enable_counter();
        Self { syst }
    }

    /// The current count (counts down).
    #[inline(always)]
    pub fn now(&self) -> u32 {
        SYST::get_current()
    }

    /// Counts elapsed from `start` (an earlier [`Meter::now`]) to now; valid for spans shorter
    /// than one 24-bit wrap (16.7 M counts, 0.67 s of guest time at 25 MHz).
    #[inline(always)]
    pub fn since(&self, start: u32) -> u32 {
        span(start, self.now())
    }

    /// Starts timing a span longer than one wrap of the 24-bit counter (e.g. deriving the tip
    /// table): the SysTick exception counts the wraps until [`long_stop`](Self::long_stop)
    /// (interrupt enabled for the duration only, so the short spans measured with
    /// [`now`](Self::now) never include a handler). The handler and its exception entry and
    /// return add a few instructions per wrap (one wrap per 10 M instructions at `-icount
    /// shift=6`). Two calls rather than one taking a closure, so that a large result (the tip
    /// table) lands in the caller's variable directly instead of passing through a return value.
    #[inline(always)]
    pub fn long_start(&mut self) -> u64 {
        WRAPS.store(0, Ordering::Relaxed);
        self.syst.clear_current();
        self.syst.enable_interrupt();
        Self::long_now()
    }

    /// The SysTick counts since `start` ([`long_start`](Self::long_start)), wraps included;
    /// stops counting wraps.
    #[inline(always)]
    pub fn long_stop(&mut self, start: u64) -> u64 {
        let end = Self::long_now();
        self.syst.disable_interrupt();
        end.saturating_sub(start)
    }

    /// Counts elapsed since the last [`clear_current`](SYST::clear_current), wraps included.
    /// A wrap that happened but whose exception is still pending (the counter was reloaded,
    /// so it reads high) is counted here; reads racing the handler are retried.
    fn long_now() -> u64 {
        loop {
            let w1 = WRAPS.load(Ordering::Relaxed);
            let v = SYST::get_current();
            let pending = SCB::is_pendst_pending();
            let w2 = WRAPS.load(Ordering::Relaxed);
            if w1 == w2 {
                let wraps = u64::from(w1) + u64::from(pending && v > MASK / 2);
                return wraps * (u64::from(MASK) + 1) + u64::from(MASK - v);
            }
        }
    }

    /// Times a loop of exactly `2 * CALIBRATION_ITERATIONS` instructions.
    pub fn calibrate(&self) -> Calibration {
        let start = self.now();
        // SAFETY: a register-only countdown loop, no memory or stack access.
        unsafe {
            asm!(
                "2:",
                "subs {n}, {n}, #1",
                "bne 2b",
                n = inout(reg) CALIBRATION_ITERATIONS => _,
                options(nomem, nostack),
            );
        }
        let counts = self.since(start);
        Calibration {
            counts,
            instructions: 2 * CALIBRATION_ITERATIONS,
        }
    }
}

/// Per-span statistics in SysTick counts.
#[derive(Clone, Copy)]
pub struct Stats {
    /// Number of spans recorded.
    pub n: u64,
    /// Sum of all spans.
    pub total: u64,
    /// Shortest span.
    pub min: u32,
    /// Longest span.
    pub max: u32,
    /// The caller's label (e.g. the controller time) of the longest span.
    pub max_at: u64,
}

impl Stats {
    /// No spans yet.
    pub const fn new() -> Self {
        Self {
            n: 0,
            total: 0,
            min: u32::MAX,
            max: 0,
            max_at: 0,
        }
    }

    /// Records one span labelled `at` (the first of equal longest spans keeps its label).
    pub fn add(&mut self, counts: u32, at: u64) {
        self.n += 1;
        self.total += u64::from(counts);
        self.min = self.min.min(counts);
        if counts > self.max || self.n == 1 {
            self.max = counts;
            self.max_at = at;
        }
    }

    /// Mean span in instructions, x10 (one decimal without float formatting).
    pub fn mean_instructions_x10(&self, cal: &Calibration) -> u64 {
        if self.n == 0 {
            0
        } else {
            cal.instructions(self.total * 10) / self.n
        }
    }
}
