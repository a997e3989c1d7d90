//! Minimal subscriber: blocks in a WaitSet until a `SensorFrame` arrives on instance
//! `example`, prints it. See `publisher.rs` for how to run the pair.

use sixbar_ipc::{
    Endpoint, IpcConfig, SensorFrame, WaitMode, Waiter, cleanup::termination_flag, new_waitset,
};
use std::sync::atomic::Ordering;
use std::time::Duration;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let stop = termination_flag()?;
    let node = Endpoint::open(&IpcConfig::new("example")?, "example-subscriber")?;
    let rx = node.rx::<SensorFrame>()?;
    let waitset = new_waitset()?;
    let waiter = Waiter::new(&rx, &waitset, WaitMode::Event)?;

    while !stop.load(Ordering::Relaxed) {
        // sleeps until the publisher's notifier fires (or 1 s passes, to look at `stop`)
        waiter.wait(Duration::from_secs(1))?;
        while let Some(frame) = rx.try_recv()? {
            let r = frame.readings();
            println!(
                "#{} t={} us L1={:.3} m",
                frame.header.sequence, r.time_us, r.actuators[0].length_m
            );
        }
    }
    Ok(())
}
