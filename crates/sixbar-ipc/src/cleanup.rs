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
            NodeState::Dead(view) => {
                match view.try_remove_stale_resources() {
                    Ok(()) => report.removed += 1,
                    Err(_) => report.failed += 1,
                }
            }
            _ => report.failed += 1,
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::iox("listing nodes", e))?;
    Ok(report)
}

fn collect(dir: &Path, prefix: &str, recurse: bool, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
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
