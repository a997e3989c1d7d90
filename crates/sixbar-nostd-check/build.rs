//! Links the check binary without the C runtime's start files: it has its own `_start`.
//! (Set here and not in RUSTFLAGS, which would also reach build scripts.)
fn main() {
    println!("cargo:rustc-link-arg-bins=-nostartfiles");
    println!("cargo:rerun-if-changed=build.rs");
}
