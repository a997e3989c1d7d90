//! Clean shutdown and cleanup after a crash.
//!
//! * [`termination_flag`]: SIGINT/SIGTERM set a flag that the process loops poll, so that
//!   they return, every destructor runs and iceoryx2 removes the process's shared memory. A
//!   second SIGINT/SIGTERM while the first is still being handled exits at once (code 1).
//! * [`cleanup_dead_nodes`]: what iceoryx2 also does when a node is created: removes the
//!   resources of processes that died (`kill -9`) without cleaning up.
//! * [`leftover_files`]: every file under `/dev/shm` and the iceoryx2 root (`/tmp/iceoryx2`)
//!   whose name starts with the prefix, to check that nothing was left behind.

use crate::{IpcConfig, IpcError, Service};
use iceoryx2::node::{Node, NodeState};
use iceoryx2::prelude::CallbackProgression;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, OnceLock};

/// The flag that SIGINT and SIGTERM set. The handlers are installed on the first call.
pub fn termination_flag() -> Result<Arc<AtomicBool>, IpcError> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    if let Some(f) = FLAG.get() {
        return Ok(f.clone());
    }
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        // order matters: the conditional exit sees the flag as it was before this signal
        signal_hook::flag::register_conditional_shutdown(sig, 1, flag.clone())
            .and_then(|_| signal_hook::flag::register(sig, flag.clone()))
            .map_err(|e| IpcError::iox("installing the SIGINT/SIGTERM handler", e))?;
    }
    Ok(FLAG.get_or_init(|| flag).clone())
}

/// Result of [`cleanup_dead_nodes`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Nodes alive.
    pub alive: usize,
    /// Dead nodes whose resources were removed.
    pub removed: usize,
    /// Dead nodes that could not be cleaned (e.g. owned by another user, or being cleaned).
    pub failed: usize,
}

/// Removes the stale resources of every dead node under `config`'s prefix.
pub fn cleanup_dead_nodes(config: &IpcConfig) -> Result<CleanupReport, IpcError> {
    let iox = config.iceoryx2_config()?;
    let mut report = CleanupReport::default();
    Node::<Service>::list(&iox, |state| {
        match state {
            NodeState::Alive(_) => report.alive += 1,
            NodeState::Dead(view) => match view.try_remove_stale_resources() {
                Ok(()) => report.removed += 1,
                Err(_) => report.failed += 1,
            },
            _ => report.failed += 1,
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::iox("listing nodes", e))?;
    Ok(report)
}

fn collect(dir: &Path, prefix: &str, recurse: bool, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        let is_dir = e.file_type().map(|t| t.is_dir()).unwrap_or(false);
        if is_dir && recurse {
            collect(&path, prefix, true, out);
        } else if e.file_name().to_string_lossy().starts_with(prefix) {
            out.push(path);
        }
    }
}

/// Files iceoryx2 created for `config`'s prefix: shared memory under `/dev/shm` and the
/// node, service and event files under the iceoryx2 root. Empty after a clean shutdown of
/// every process of the prefix, or after [`cleanup_dead_nodes`].
pub fn leftover_files(config: &IpcConfig) -> Result<Vec<PathBuf>, IpcError> {
    let iox = config.iceoryx2_config()?;
    let root = PathBuf::from(iox.global.root_path().to_string());
    let mut out = Vec::new();
    collect(Path::new("/dev/shm"), config.prefix(), false, &mut out);
    collect(&root, config.prefix(), true, &mut out);
    out.sort();
    Ok(out)
}

/// When no node is alive under `config`'s prefix (after removing dead ones), removes the one
/// file iceoryx2 keeps on purpose between runs: the prefix's global management segment (a
/// node counter, `/dev/shm/<prefix>..._node.<version>.global_mgmt`). Returns whether it was
/// removed. Call it when a whole run (e.g. `sixbar demo`) is over, so that nothing of the
/// prefix stays behind.
pub fn remove_domain_if_idle(config: &IpcConfig) -> Result<bool, IpcError> {
    let report = cleanup_dead_nodes(config)?;
    if report.alive > 0 || report.failed > 0 {
        return Ok(false);
    }
    let iox = config.iceoryx2_config()?;
    // SAFETY (iceoryx2's contract): no process uses the domain any more; we just listed it
    // and found no node, alive or dead. A process that starts right now recreates it.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Service>(&iox) }
        .map_err(|e| IpcError::iox("removing the global management segment", format!("{e:?}")))
}

/// Makes a child started from `cmd` receive SIGTERM when this process dies, also by SIGKILL
/// (`PR_SET_PDEATHSIG`): a `sixbar demo` killed with `kill -9` cannot clean up its plant and
/// firmware, so the kernel asks them to stop and they clean up after themselves. A parent that
/// died between `fork` and the `prctl` is caught by comparing the parent pid.
pub fn terminate_with_parent(cmd: &mut std::process::Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: getpid(2) has no preconditions; it runs in the parent, before the fork
    let parent = unsafe { libc::getpid() };
    // SAFETY: the closure runs in the forked child before exec and calls only async-signal-safe
    // functions (prctl, getppid, raise), allocating nothing.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(
                libc::PR_SET_PDEATHSIG,
                libc::SIGTERM as libc::c_ulong,
                0,
                0,
                0,
            ) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            if libc::getppid() != parent {
                libc::raise(libc::SIGTERM);
            }
            Ok(())
        });
    }
}

/// Sends SIGTERM to process `pid` (a clean shutdown request; `Child::kill` would be SIGKILL).
pub fn terminate(pid: u32) -> std::io::Result<()> {
    let pid = libc::pid_t::try_from(pid).map_err(|_| std::io::Error::other("pid out of range"))?;
    // SAFETY: kill(2) has no memory-safety preconditions.
    if unsafe { libc::kill(pid, libc::SIGTERM) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}
