//! Minimal publisher: sends one `SensorFrame` every 100 ms on instance `example`.
//!
//! ```text
//! cargo run -p sixbar-ipc --example subscriber     # terminal 1
//! cargo run -p sixbar-ipc --example publisher      # terminal 2
//! ```
//! Stop either with Ctrl-C; both release their shared memory on the way out.

use sixbar_hal::BankReadings;
use sixbar_ipc::{Endpoint, IpcConfig, SensorFrame, cleanup::termination_flag};
use std::sync::atomic::Ordering;
use std::time::Duration;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let stop = termination_flag()?;
    let node = Endpoint::open(&IpcConfig::new("example")?, "example-publisher")?;
    let tx = node.tx::<SensorFrame>()?;
    let session = sixbar_ipc::new_session_id();

    let mut readings = BankReadings::default();
    for sequence in 1.. {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        readings.time_us = sequence * 100_000;
        readings
            .actuators
            .iter_mut()
            .for_each(|a| a.length_m = 0.2 + 0.001 * (sequence % 50) as f32);
        let frame = SensorFrame::new(session, sequence, 0, &readings);
        let subscribers = tx.send(&frame)?;
        println!(
            "sent #{sequence} t={} us to {subscribers} subscriber(s)",
            readings.time_us
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    Ok(())
}
