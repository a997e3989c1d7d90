//! The `sixbar-firmware` binary; everything is in the library (`sixbar firmware` runs the same).

use sixbar_firmware::{Args, Parser};

fn main() -> std::process::ExitCode {
    sixbar_firmware::main_with(Args::parse())
}
