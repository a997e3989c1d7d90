//! The `sixbar-firmware` binary; everything is in the library (`sixbar firmware` runs the same).

use sixbar_firmware::{Args, Parser};

fn main() -> std::process::ExitCode {
    sixbar_firmware::exit_cleanly_on_stdout_failure(1, || sixbar_firmware::main_with(Args::parse()))
}
