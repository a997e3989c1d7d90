//! CPU pinning (what `taskset` does) through `sched_setaffinity(2)`.

use std::io;

/// Number of CPUs a `cpu_set_t` can describe.
const SET_CAPACITY: usize = libc::CPU_SETSIZE as usize;

/// The CPUs the calling thread may run on, ascending.
pub fn allowed_cpus() -> io::Result<Vec<usize>> {
    cpus_of(0)
}

/// The CPUs thread/process `pid` may run on (0: the calling thread).
pub fn cpus_of(pid: libc::pid_t) -> io::Result<Vec<usize>> {
    // SAFETY: an all-zero cpu_set_t is a valid empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: `set` is valid for writes of size_of::<cpu_set_t>() bytes.
    if unsafe { libc::sched_getaffinity(pid, std::mem::size_of::<libc::cpu_set_t>(), &mut set) }
        != 0
    {
        return Err(io::Error::last_os_error());
    }
    // SAFETY: CPU_ISSET only reads the set; the index is below CPU_SETSIZE.
    Ok((0..SET_CAPACITY)
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
        .collect())
}

/// Restricts thread/process `pid` (0: the calling thread) to `cpus`. Threads it creates later
/// inherit the mask. Fails for an empty list, a CPU number beyond the set's capacity, or a CPU
/// that does not exist or is not allowed (EINVAL from the kernel).
pub fn pin(pid: libc::pid_t, cpus: &[usize]) -> io::Result<()> {
    if cpus.is_empty() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "no CPU to pin to",
        ));
    }
    // SAFETY: an all-zero cpu_set_t is a valid empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus {
        if c >= SET_CAPACITY {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("CPU {c} is beyond {SET_CAPACITY}"),
            ));
        }
        // SAFETY: the index is below CPU_SETSIZE.
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    // SAFETY: `set` is a valid cpu_set_t of the size passed.
    if unsafe { libc::sched_setaffinity(pid, std::mem::size_of::<libc::cpu_set_t>(), &set) } != 0 {
        let e = io::Error::last_os_error();
        return Err(io::Error::new(
            e.kind(),
            format!("pinning to CPU(s) {cpus:?}: {e}"),
        ));
    }
    Ok(())
}

/// Pins the calling thread to one CPU.
pub fn pin_current(cpu: usize) -> io::Result<()> {
    pin(0, &[cpu])
}

/// Restores the calling thread's mask when dropped (after a pinned measurement).
pub struct MaskGuard(Vec<usize>);

impl MaskGuard {
    /// Remembers the calling thread's current mask.
    pub fn save() -> io::Result<Self> {
        allowed_cpus().map(Self)
    }
}

impl Drop for MaskGuard {
    fn drop(&mut self) {
        // Best effort: the mask was valid when saved.
        let _ = pin(0, &self.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pin_and_restore_in_a_thread() {
        std::thread::spawn(|| {
            let before = allowed_cpus().unwrap();
            assert!(!before.is_empty());
            {
                let _g = MaskGuard::save().unwrap();
                pin_current(before[0]).unwrap();
                assert_eq!(allowed_cpus().unwrap(), vec![before[0]]);
            }
            assert_eq!(allowed_cpus().unwrap(), before);
        })
        .join()
        .unwrap();
    }

    #[test]
    fn bad_cpus_are_errors() {
        std::thread::spawn(|| {
            assert!(pin(0, &[]).is_err());
            assert!(pin(0, &[SET_CAPACITY]).is_err());
            // a CPU number that no machine here has: the kernel refuses with EINVAL
            assert!(pin_current(SET_CAPACITY - 1).is_err());
        })
        .join()
        .unwrap();
    }
}
