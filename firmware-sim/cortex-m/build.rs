//! Puts memory.x where the linker finds it (cortex-m-rt's link.x includes it), and the
//! processor-in-the-loop trace of the rolling-gait check where `main.rs` embeds it.
//!
//! `SIXBAR_PIL_TRACE=/path/to/rolling.trace` (scripts/check-embedded.sh makes it with
//! `crates/sixbar-record/examples/pil_trace.rs`) is copied to `$OUT_DIR/pil.trace`; without it
//! the file is empty and the firmware reports that it has no trace to replay.
use std::{env, fs, path::PathBuf};

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    fs::copy("memory.x", out.join("memory.x")).expect("copy memory.x");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=SIXBAR_PIL_TRACE");
    let trace = out.join("pil.trace");
    match env::var_os("SIXBAR_PIL_TRACE").filter(|p| !p.is_empty()) {
        Some(p) => {
            let p = PathBuf::from(p);
            println!("cargo:rerun-if-changed={}", p.display());
            fs::copy(&p, &trace)
                .unwrap_or_else(|e| panic!("SIXBAR_PIL_TRACE={}: {e}", p.display()));
        }
        None => fs::write(&trace, []).expect("write an empty trace"),
    }
}
