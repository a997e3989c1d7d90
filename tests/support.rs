//! Helpers for the end-to-end tests: the real `sixbar` binary (built once, fresh), processes
//! with captured output and clean kill/terminate, a scratch iceoryx2 prefix per test that is
//! cleaned up afterwards, and an observer of an instance's frames.
//!
//! Every test runs on its own instance name *and* iceoryx2 prefix, so tests in parallel (and
//! other runs on the machine) never see each other.

use sixbar_ipc::cleanup::{cleanup_dead_nodes, leftover_files, remove_domain_if_idle, terminate};
use sixbar_ipc::{ActuatorCommandFrame, Endpoint, IpcConfig, Rx, SensorFrame, TelemetryFrame};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// The directory of the workspace's binaries (`target/<profile>`), next to the test's `deps/`.
fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    exe.parent()
        .and_then(Path::parent)
        .expect("target/<profile>/deps/<test>")
        .to_path_buf()
}

/// Builds `sixbar`, `sixbar-firmware` and the `own_controller` example once per test process
/// with the cargo that runs the tests (a no-op when `cargo test --workspace` built them
/// already), so a test never runs a stale binary. `SIXBAR_E2E_NO_BUILD=1` skips it.
fn ensure_built() {
    static BUILT: OnceLock<()> = OnceLock::new();
    BUILT.get_or_init(|| {
        if std::env::var_os("SIXBAR_E2E_NO_BUILD").is_some() {
            return;
        }
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
        let dir = bin_dir();
        let mut cmd = Command::new(cargo);
        cmd.args([
            "build",
            "--quiet",
            "-p",
            "sixbar-cli",
            "-p",
            "sixbar-firmware",
            "-p",
            "sixbar-ipc",
            "--bins",
            "--example",
            "own_controller",
        ]);
        if dir.file_name().is_some_and(|n| n == "release") {
            cmd.arg("--release");
        }
        if let Some(target) = dir.parent() {
            cmd.arg("--target-dir").arg(target);
        }
        let status = cmd.status().expect("running cargo build");
        assert!(
            status.success(),
            "cargo build of the binaries failed: {status}"
        );
    });
}

/// Path of the `sixbar` binary.
pub fn sixbar() -> PathBuf {
    ensure_built();
    bin_dir().join("sixbar")
}

/// Path of the standalone `sixbar-firmware` binary.
pub fn firmware() -> PathBuf {
    ensure_built();
    bin_dir().join("sixbar-firmware")
}

/// Path of the `own_controller` example of `sixbar-ipc` (a controller of one's own).
pub fn own_controller() -> PathBuf {
    ensure_built();
    bin_dir().join("examples").join("own_controller")
}

/// A test's own instance and iceoryx2 prefix, and a scratch directory. On drop: dead nodes
/// removed, the prefix's domain segment removed, the directory deleted.
pub struct Scratch {
    /// Instance and prefix.
    pub ipc: IpcConfig,
    /// Scratch directory for outputs.
    pub dir: PathBuf,
}

impl Scratch {
    /// A fresh scratch area for test `name`.
    pub fn new(name: &str) -> Self {
        static N: AtomicU64 = AtomicU64::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let pid = std::process::id();
        let ipc =
            IpcConfig::with_prefix(name, &format!("sxe2e{pid}x{n}_")).expect("valid test names");
        let dir = std::env::temp_dir().join(format!("sixbar-e2e-{pid}-{n}-{name}"));
        std::fs::create_dir_all(&dir).expect("scratch dir");
        Self { ipc, dir }
    }

    /// `--instance NAME --prefix PREFIX` for a child process.
    pub fn ipc_args(&self) -> [String; 4] {
        [
            "--instance".into(),
            self.ipc.instance().to_string(),
            "--prefix".into(),
            self.ipc.prefix().to_string(),
        ]
    }

    /// A path in the scratch directory.
    pub fn path(&self, file: &str) -> PathBuf {
        self.dir.join(file)
    }

    /// Files iceoryx2 still has for this prefix, after dead-node cleanup and, if no node is
    /// alive, removal of the domain segment.
    pub fn leftovers(&self) -> Vec<PathBuf> {
        let _ = remove_domain_if_idle(&self.ipc);
        leftover_files(&self.ipc).expect("listing leftovers")
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = cleanup_dead_nodes(&self.ipc);
        let _ = remove_domain_if_idle(&self.ipc);
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// A child process with stdout/stderr captured to files; killed on drop if still running.
pub struct Proc {
    /// Name for messages.
    pub name: String,
    child: Child,
    stdout: PathBuf,
    stderr: PathBuf,
}

impl Proc {
    /// Spawns `program args` with output captured under `scratch` as `<name>.out/.err`.
    pub fn spawn(scratch: &Scratch, name: &str, program: &Path, args: &[String]) -> Self {
        let stdout = scratch.path(&format!("{name}.out"));
        let stderr = scratch.path(&format!("{name}.err"));
        let child = Command::new(program)
            .args(args)
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&stdout).expect("stdout file"))
            .stderr(std::fs::File::create(&stderr).expect("stderr file"))
            .spawn()
            .unwrap_or_else(|e| panic!("spawning {name} ({}): {e}", program.display()));
        Self {
            name: name.to_string(),
            child,
            stdout,
            stderr,
        }
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// SIGTERM.
    pub fn terminate(&self) {
        terminate(self.pid()).expect("SIGTERM");
    }

    /// SIGINT.
    pub fn interrupt(&self) {
        self.signal("INT");
    }

    /// SIGSTOP: the process stands still (as in a debugger) until [`Proc::resume`].
    pub fn pause(&self) {
        self.signal("STOP");
    }

    /// SIGCONT: a process stopped by [`Proc::pause`] goes on.
    pub fn resume(&self) {
        self.signal("CONT");
    }

    /// `kill -NAME pid`.
    fn signal(&self, name: &str) {
        let status = Command::new("kill")
            .arg(format!("-{name}"))
            .arg(self.pid().to_string())
            .status()
            .unwrap_or_else(|e| panic!("kill -{name}: {e}"));
        assert!(status.success(), "kill -{name} {}: {status}", self.pid());
    }

    /// SIGKILL, and reap.
    pub fn kill9(&mut self) {
        self.child.kill().expect("SIGKILL");
        self.child.wait().expect("reaping");
    }

    /// Whether it is still running.
    pub fn running(&mut self) -> bool {
        self.child.try_wait().expect("try_wait").is_none()
    }

    /// Waits at most `timeout` for the exit; panics (with the output) if it does not exit.
    pub fn wait(&mut self, timeout: Duration) -> ExitStatus {
        let end = Instant::now() + timeout;
        loop {
            if let Some(s) = self.child.try_wait().expect("try_wait") {
                return s;
            }
            if Instant::now() >= end {
                let _ = self.child.kill();
                let _ = self.child.wait();
                panic!(
                    "{} did not exit within {timeout:?}\n{}",
                    self.name,
                    self.output()
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Waits and asserts a successful exit.
    pub fn wait_success(&mut self, timeout: Duration) {
        let s = self.wait(timeout);
        assert!(
            s.success(),
            "{} exited with {s}\n{}",
            self.name,
            self.output()
        );
    }

    /// Captured stdout.
    pub fn stdout(&self) -> String {
        std::fs::read_to_string(&self.stdout).unwrap_or_default()
    }

    /// Captured stderr.
    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// Both, for failure messages.
    pub fn output(&self) -> String {
        format!(
            "--- {} stdout\n{}\n--- {} stderr\n{}",
            self.name,
            self.stdout(),
            self.name,
            self.stderr()
        )
    }

    /// Stdout parsed as one JSON document.
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_str(self.stdout().trim())
            .unwrap_or_else(|e| panic!("{} printed no JSON ({e})\n{}", self.name, self.output()))
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if self.running() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Polls `f` every millisecond until it holds or `timeout` passes; returns whether it held.
pub fn wait_until(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + timeout;
    loop {
        if f() {
            return true;
        }
        if Instant::now() >= end {
            return false;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Watches an instance's command, sensor and telemetry frames from the test process.
pub struct Observer {
    _node: Endpoint,
    commands: Rx<ActuatorCommandFrame>,
    state: Rx<SensorFrame>,
    telemetry: Rx<TelemetryFrame>,
    /// Newest command frame seen.
    pub command: Option<ActuatorCommandFrame>,
    /// Newest sensor frame seen.
    pub sensor: Option<SensorFrame>,
    /// Newest telemetry frame seen.
    pub telem: Option<TelemetryFrame>,
}

impl Observer {
    /// Opens an observer node on the scratch instance.
    pub fn new(scratch: &Scratch) -> Self {
        let node = Endpoint::open(&scratch.ipc, "e2e-observer").expect("observer node");
        Self {
            commands: node.rx().expect("command subscriber"),
            state: node.rx().expect("state subscriber"),
            telemetry: node.rx().expect("telemetry subscriber"),
            _node: node,
            command: None,
            sensor: None,
            telem: None,
        }
    }

    /// Takes in every pending frame, keeping the newest of each kind.
    pub fn poll(&mut self) -> &mut Self {
        if let Some(f) = self.commands.latest().expect("commands") {
            self.command = Some(f);
        }
        if let Some(f) = self.state.latest().expect("state") {
            self.sensor = Some(f);
        }
        if let Some(f) = self.telemetry.latest().expect("telemetry") {
            self.telem = Some(f);
        }
        self
    }

    /// Polls until `f` holds for the observer or `timeout` passes.
    pub fn until(&mut self, timeout: Duration, mut f: impl FnMut(&Self) -> bool) -> bool {
        wait_until(timeout, || f(self.poll()))
    }
}
