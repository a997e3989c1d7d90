//! The no_std leak check (see Cargo.toml): a freestanding Linux binary that links and exercises
//! every no_std crate of sixbar, then exits through the `exit_group` syscall.
//!
//! * its own `#[panic_handler]`: a dependency that links std brings a second `panic_impl` and
//!   the build fails ("found duplicate lang item `panic_impl`");
//! * no `#[global_allocator]`: a dependency that allocates fails the build too;
//! * each crate is really used below (an unreferenced dependency would not be linked at all);
//! * `_start` is ours (linked with `-nostartfiles` from build.rs), nothing of libc is used; the
//!   four memory functions the compiler emits calls to are defined in [`mem`] (hence
//!   `#![no_builtins]`, so that their loops are not turned back into calls to themselves).
//!
//! It also runs the reference gait (Table 4, 1 kHz, mock bank) and prints
//! `sixbar-nostd-check: ok fnv1a64=0x... ticks=N`, the same line format as `sixbar gait --digest`,
//! so the freestanding build can be compared with the host CLI. Exit status 0 on success, 1 on a
//! failed check, 101 on a panic.
#![no_std]
#![no_main]
#![no_builtins]

use core::fmt::Write;
use core::panic::PanicInfo;

use sixbar_control::{
    Controller, ControllerConfig, Schedule, ScheduleParams, TimetableGait, run_on_mock,
};
use sixbar_hal::mock::MockBank;
use sixbar_model::Robot;
#[allow(unused_imports)]
use sixbar_msgs as _;

#[cfg(feature = "leak-alloc")]
use leaky_alloc as _;
#[cfg(feature = "leak-std")]
use leaky_std as _;

#[cfg(not(target_os = "linux"))]
compile_error!("the no_std check is a freestanding Linux binary (x86_64 or aarch64)");

mod sys {
    #[cfg(target_arch = "x86_64")]
    core::arch::global_asm!(
        ".globl _start",
        "_start:",
        "xor ebp, ebp",
        "and rsp, -16",
        "call {entry}",
        "ud2",
        entry = sym super::entry,
    );

    #[cfg(target_arch = "aarch64")]
    core::arch::global_asm!(
        ".globl _start",
        "_start:",
        "mov x29, #0",
        "mov x30, #0",
        "bl {entry}",
        "brk #0",
        entry = sym super::entry,
    );

    /// `exit_group(code)`.
    pub fn exit(code: i32) -> ! {
        // SAFETY: exit_group takes one integer argument and does not return.
        unsafe {
            #[cfg(target_arch = "x86_64")]
            core::arch::asm!("syscall", in("rax") 231usize, in("rdi") code as isize, options(noreturn, nostack));
            #[cfg(target_arch = "aarch64")]
            core::arch::asm!("svc #0", in("x8") 94usize, in("x0") code as isize, options(noreturn, nostack));
        }
    }

    /// `write(1, bytes)`, all of it (best effort: errors are ignored).
    pub fn write_stdout(mut bytes: &[u8]) {
        while !bytes.is_empty() {
            let n: isize;
            // SAFETY: write(2) reads `len` bytes from a valid buffer; no memory is written.
            unsafe {
                #[cfg(target_arch = "x86_64")]
                core::arch::asm!(
                    "syscall",
                    inlateout("rax") 1isize => n,
                    in("rdi") 1usize,
                    in("rsi") bytes.as_ptr(),
                    in("rdx") bytes.len(),
                    lateout("rcx") _,
                    lateout("r11") _,
                    options(nostack, readonly),
                );
                #[cfg(target_arch = "aarch64")]
                core::arch::asm!(
                    "svc #0",
                    in("x8") 64usize,
                    inlateout("x0") 1isize => n,
                    in("x1") bytes.as_ptr(),
                    in("x2") bytes.len(),
                    options(nostack, readonly),
                );
            }
            if n <= 0 {
                return;
            }
            bytes = bytes.get(n as usize..).unwrap_or(&[]);
        }
    }
}

/// The C memory functions that `core` code calls (normally from libc), byte by byte.
mod mem {
    /// # Safety
    /// `dest` and `src` valid for `n` bytes, not overlapping.
    #[unsafe(no_mangle)]
    pub unsafe extern "C" fn memcpy(dest: *mut u8, src: *const u8, n: usize) -> *mut u8 {
        for i in 0..n {
            // SAFETY: the caller guarantees both ranges.
            unsafe { *dest.add(i) = *src.add(i) };
        }
        dest
    }

    /// # Safety
    /// `dest` and `src` valid for `n` bytes (they may overlap).
    #[unsafe(no_mangle)]
    pub unsafe extern "C" fn memmove(dest: *mut u8, src: *const u8, n: usize) -> *mut u8 {
        if (dest as usize) <= (src as usize) {
            for i in 0..n {
                // SAFETY: as above; copying forwards is safe when dest precedes src.
                unsafe { *dest.add(i) = *src.add(i) };
            }
        } else {
            for i in (0..n).rev() {
                // SAFETY: as above; copying backwards is safe when dest follows src.
                unsafe { *dest.add(i) = *src.add(i) };
            }
        }
        dest
    }

    /// # Safety
    /// `s` valid for `n` bytes.
    #[unsafe(no_mangle)]
    pub unsafe extern "C" fn memset(s: *mut u8, c: i32, n: usize) -> *mut u8 {
        for i in 0..n {
            // SAFETY: the caller guarantees the range.
            unsafe { *s.add(i) = c as u8 };
        }
        s
    }

    /// # Safety
    /// `a` and `b` valid for `n` bytes.
    #[unsafe(no_mangle)]
    pub unsafe extern "C" fn memcmp(a: *const u8, b: *const u8, n: usize) -> i32 {
        for i in 0..n {
            // SAFETY: the caller guarantees both ranges.
            let (x, y) = unsafe { (*a.add(i), *b.add(i)) };
            if x != y {
                return i32::from(x) - i32::from(y);
            }
        }
        0
    }

    /// # Safety
    /// `a` and `b` valid for `n` bytes.
    #[unsafe(no_mangle)]
    pub unsafe extern "C" fn bcmp(a: *const u8, b: *const u8, n: usize) -> i32 {
        // SAFETY: same contract.
        unsafe { memcmp(a, b, n) }
    }
}

/// A fixed buffer for formatting without an allocator.
struct Line {
    buf: [u8; 256],
    len: usize,
}

impl Write for Line {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let end = self.len + s.len();
        self.buf
            .get_mut(self.len..end)
            .ok_or(core::fmt::Error)?
            .copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

fn say(args: core::fmt::Arguments<'_>) {
    let mut l = Line {
        buf: [0; 256],
        len: 0,
    };
    let _ = l.write_fmt(args);
    sys::write_stdout(l.buf.get(..l.len).unwrap_or(&[]));
}

#[panic_handler]
fn panic(_: &PanicInfo<'_>) -> ! {
    sys::write_stdout(b"sixbar-nostd-check: panic\n");
    sys::exit(101)
}

/// Referenced by the precompiled `core` (built with unwinding) in dev builds; never called
/// with `panic = "abort"`.
#[unsafe(no_mangle)]
pub extern "C" fn rust_eh_personality() {}

extern "C" fn entry() -> ! {
    sys::exit(match check() {
        Ok(()) => 0,
        Err(what) => {
            say(format_args!("sixbar-nostd-check: FAILED: {what}\n"));
            1
        }
    })
}

fn check() -> Result<(), &'static str> {
    // sixbar-model: the paper's robot (nalgebra, libm)
    let robot = Robot::paper();
    let bars = robot.bar_lengths_m();
    if bars.iter().any(|l| (l - 0.18).abs() > 1e-9) || robot.strings().len() != 24 {
        return Err("sixbar-model: unexpected paper robot");
    }
    // sixbar-control: the schedule parser on the paper's own text
    let parsed = Schedule::parse(sixbar_control::PAPER_TABLE4_TEXT, ScheduleParams::default())
        .map_err(|_| "sixbar-control: Table 4 text does not parse")?;
    if parsed != Schedule::paper_table4() {
        return Err("sixbar-control: parsed Table 4 differs");
    }
    // sixbar-control + sixbar-hal: the reference run of `sixbar gait --digest`
    let mut ctrl = Controller::new(ControllerConfig::default(), TimetableGait::paper())
        .map_err(|_| "sixbar-control: default configuration refused")?;
    let mut bank = MockBank::default();
    let report = run_on_mock(&mut ctrl, &mut bank, 1_000, 200_000, |_, _| {})
        .map_err(|_| "sixbar-control: the Table 4 run did not complete")?;

    #[cfg(feature = "leak-std")]
    let _ = leaky_std::leak();
    #[cfg(feature = "leak-alloc")]
    let _ = leaky_alloc::leak();

    say(format_args!(
        "sixbar-nostd-check: ok fnv1a64={:#018x} ticks={} (protocol v{})\n",
        report.digest.digest(),
        report.digest.count(),
        sixbar_msgs::PROTOCOL_VERSION
    ));
    Ok(())
}
