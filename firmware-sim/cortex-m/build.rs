//! Host side of the firmware build:
//!
//! * puts memory.x where the linker finds it (cortex-m-rt's link.x includes it);
//! * derives the rolling gait's tip table of the paper robot (`TipTable::derive`, the same code
//!   the firmware would otherwise run at boot) and writes its postcard encoding to
//!   `$OUT_DIR/tip_table.postcard`, which `main.rs` embeds and decodes at boot. Before writing
//!   it, the encoding is decoded again here: it must give the same table and the same bytes;
//! * copies the processor-in-the-loop trace of the rolling-gait check to `$OUT_DIR/pil.trace`:
//!   `SIXBAR_PIL_TRACE=/path/to/rolling.trace` (scripts/check-embedded.sh makes it with
//!   `crates/sixbar-record/examples/pil_trace.rs`); without it the file is empty and the
//!   firmware reports that it has no trace to replay.
//!
//! Cargo re-runs this script when it or one of its dependencies (sixbar-control,
//! sixbar-model) changes, so the embedded table always comes from the current model code.
use sixbar_control::TipTable;
use sixbar_model::Robot;
use std::{env, fs, path::PathBuf};

/// Room for the encoding (the paper robot's table takes about 19 KB).
const MAX_TABLE_BYTES: usize = 64 * 1024;

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    fs::copy("memory.x", out.join("memory.x")).expect("copy memory.x");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=build.rs");

    let table = TipTable::derive(&Robot::paper())
        .unwrap_or_else(|e| panic!("TipTable::derive(&Robot::paper()): {e}"));
    let mut buf = vec![0u8; MAX_TABLE_BYTES];
    let bytes = table
        .to_postcard(&mut buf)
        .unwrap_or_else(|e| panic!("encoding the tip table: {e}"))
        .to_vec();
    let back = TipTable::from_postcard(&bytes)
        .unwrap_or_else(|e| panic!("the encoded tip table does not decode: {e}"));
    let again = back
        .to_postcard(&mut buf)
        .expect("re-encoding the tip table");
    assert!(
        back == table && *again == *bytes,
        "the tip table does not survive its encoding"
    );
    fs::write(out.join("tip_table.postcard"), &bytes).expect("write the tip table");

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
