//! Output that cannot be written: stdout closed by its reader (`sixbar model | head -1`) or full
//! (`> /dev/full`) ends the process with a clear status, never a panic.

use sixbar_e2e::sixbar;
use std::fs::File;
use std::process::{Command, Stdio};

/// Runs `exe ARGS` with stdin closed and stdout on `stdout` (captured when `None`): (exit
/// code, stderr).
fn run(
    exe: &std::path::Path,
    args: impl IntoIterator<Item = impl AsRef<std::ffi::OsStr>>,
    stdout: Option<Stdio>,
) -> (Option<i32>, String) {
    let mut cmd = Command::new(exe);
    cmd.args(args).stdin(Stdio::null());
    if let Some(s) = stdout {
        cmd.stdout(s);
    }
    let out = cmd.output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Runs `exe ARGS` with stdout a pipe whose reader is gone before the process starts (so its
/// first write fails, whatever the timing).
fn with_closed_stdout(exe: &std::path::Path, args: &[&str]) -> (Option<i32>, String) {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    run(exe, args, Some(writer.into()))
}

/// Runs `sixbar ARGS` with stdout captured.
fn run_sixbar<S: AsRef<std::ffi::OsStr>>(
    args: impl IntoIterator<Item = S>,
) -> (Option<i32>, String) {
    run(&sixbar(), args, None)
}

/// Runs `exe ARGS` with stdout on `/dev/full`.
fn with_full_stdout(exe: &std::path::Path, args: &[&str]) -> (Option<i32>, String) {
    run(exe, args, Some(File::create("/dev/full").unwrap().into()))
}

#[test]
fn a_closed_stdout_ends_quietly_as_a_broken_pipe() {
    for args in [&["model"][..], &["gait", "--digest"], &["model", "--json"]] {
        let (code, err) = with_closed_stdout(&sixbar(), args);
        assert_eq!(code, Some(141), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn a_full_stdout_is_an_error_not_a_panic() {
    let cases: [(&std::path::Path, &[&str], i32); 3] = [
        (&sixbar(), &["model"], 2),
        (
            &sixbar(),
            &["simulate", "--duration", "0.1", "--dt", "1e-3", "--json"],
            2,
        ),
        (&sixbar(), &["gait", "--digest"], 2),
    ];
    for (exe, args, want) in cases {
        let (code, err) = with_full_stdout(exe, args);
        assert_eq!(code, Some(want), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(
            err.contains("error: failed printing to stdout: No space left on device"),
            "{args:?}: {err}"
        );
    }
}

#[test]
fn an_output_file_that_cannot_be_written_is_named_in_the_error() {
    for (args, want) in [
        (
            &[
                "simulate",
                "--duration",
                "0.2",
                "--dt",
                "1e-3",
                "--out",
                "/dev/full",
            ][..],
            "error: writing /dev/full: No space left on device",
        ),
        (
            &[
                "simulate",
                "--duration",
                "0.2",
                "--dt",
                "1e-3",
                "--record",
                "/dev/full",
            ],
            "error: finishing the recording /dev/full",
        ),
        (&["gait", "--csv", "/dev/full"], "error: writing /dev/full"),
    ] {
        let (code, err) = run_sixbar(args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
    }
}

#[test]
fn a_demo_names_the_file_its_plant_or_firmware_could_not_write() {
    let s = sixbar_e2e::Scratch::new("demo-full");
    for (flag, want) in [
        ("--out", "error: writing the trajectory CSV /dev/full"),
        ("--record", "error: finishing the recording /dev/full"),
    ] {
        let args = [
            "demo",
            "--duration",
            "0.5",
            "--dt",
            "1e-3",
            flag,
            "/dev/full",
        ];
        let ipc = s.ipc_args();
        let (code, err) = run_sixbar(args.iter().copied().chain(ipc.iter().map(String::as_str)));
        assert_eq!(code, Some(2), "{flag}: {err}");
        assert!(
            err.contains(want) && !err.contains("panicked"),
            "{flag}: {err}"
        );
    }
}

#[test]
fn a_recording_to_a_device_that_cannot_sync_succeeds() {
    // /dev/null takes the log and refuses fsync (EINVAL): only a regular file is synced
    let (code, err) = run_sixbar([
        "simulate",
        "--duration",
        "0.2",
        "--dt",
        "1e-3",
        "--record",
        "/dev/null",
    ]);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("to /dev/null; 0 lost"), "{err}");
}

#[test]
fn an_output_directory_that_is_a_file_is_refused_before_the_work() {
    let s = sixbar_e2e::Scratch::new("out-dir-file");
    let log = s.path("run.log");
    let file = s.path("a-file");
    std::fs::write(&file, "x").unwrap();
    let (log_s, file_s) = (log.to_str().unwrap(), file.to_str().unwrap());
    let (code, err) = run_sixbar([
        "simulate",
        "--duration",
        "0.1",
        "--dt",
        "1e-3",
        "--record",
        log_s,
    ]);
    assert_eq!(code, Some(0), "{err}");
    for (args, flag) in [
        (vec!["export", log_s, "--csv", file_s], "--csv"),
        (vec!["report", log_s, "--out", file_s], "--out"),
        (vec!["bench", "--quick", "--out", file_s], "--out"),
    ] {
        let (code, err) = run_sixbar(&args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(
            err.contains(&format!("{flag} {file_s}: exists and is not a directory")),
            "{args:?}: {err}"
        );
    }
}
