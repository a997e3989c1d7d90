//! Stack high-water mark by painting.
//!
//! cortex-m-rt's `paint-stack` feature fills everything between `_stack_end` (the end of
//! `.bss`/`.uninit`) and `_stack_start` (top of RAM) with [`PAINT`] before `main`. The lowest
//! word that no longer holds the paint is the deepest the stack has reached. [`repaint_below_sp`]
//! paints again below the current stack pointer, so the depth of one phase (the control loop)
//! can be measured relative to the frame that runs it.

use core::arch::asm;
use core::ptr::addr_of;

/// The paint value cortex-m-rt uses (`cortex_m_rt::STACK_PAINT_VALUE`).
pub const PAINT: u32 = cortex_m_rt::STACK_PAINT_VALUE;

unsafe extern "C" {
    static _stack_start: u32;
    static _stack_end: u32;
}

/// Top of the stack (initial SP), from the linker script.
pub fn top() -> usize {
    addr_of!(_stack_start) as usize
}

/// Lowest address the stack may grow to, from the linker script.
pub fn limit() -> usize {
    addr_of!(_stack_end) as usize
}

/// The current stack pointer.
#[inline(always)]
pub fn sp() -> usize {
    let sp: usize;
    // SAFETY: reads SP only.
    unsafe { asm!("mov {}, sp", out(reg) sp, options(nomem, nostack, preserves_flags)) };
    sp
}

/// Paints `[limit(), SP)` again. Runs entirely in registers, so it does not touch the memory it
/// paints; nothing else runs meanwhile (no interrupts are enabled in this firmware).
#[inline(always)]
pub fn repaint_below_sp() {
    // SAFETY: writes only below the current SP and above `_stack_end`: unused stack.
    unsafe {
        asm!(
            "mov {end}, sp",
            "2:",
            "cmp {p}, {end}",
            "bhs 3f",
            "str {v}, [{p}], #4",
            "b 2b",
            "3:",
            p = inout(reg) limit() => _,
            end = out(reg) _,
            v = in(reg) PAINT,
            options(nostack),
        );
    }
}

/// The lowest address written since the last painting (`top()` if the whole region still holds
/// the paint).
pub fn lowest_used() -> usize {
    let mut p = limit();
    while p < top() {
        // SAFETY: `p` is word-aligned (the linker script asserts `_stack_end % 4 == 0`) and
        // inside the RAM region between the two linker symbols.
        if unsafe { core::ptr::read_volatile(p as *const u32) } != PAINT {
            return p;
        }
        p += 4;
    }
    top()
}

/// A stack depth measurement in progress: [`Mark::paint`] repaints below the current stack
/// pointer, [`Mark::depth`] is the stack used below it since. The same as [`measure`] for code
/// whose result is large: it lands in the caller's variable directly instead of passing through
/// `measure`'s return value (a 21 KB tip table would be copied once more).
pub struct Mark(usize);

impl Mark {
    /// Repaints below the stack pointer and remembers it.
    #[inline(always)]
    pub fn paint() -> Self {
        let frame = sp();
        repaint_below_sp();
        Self(frame)
    }

    /// Bytes used below the painted stack pointer since [`paint`](Self::paint).
    #[inline(always)]
    pub fn depth(&self) -> usize {
        self.0.saturating_sub(lowest_used())
    }
}

/// Runs `f` and returns its result and the stack it used below the caller's stack pointer
/// (bytes). `f` should call `#[inline(never)]` functions: locals inlined into the caller's frame
/// are above the measured region.
#[inline(always)]
pub fn measure<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let frame = sp();
    repaint_below_sp();
    let r = f();
    (r, frame.saturating_sub(lowest_used()))
}
