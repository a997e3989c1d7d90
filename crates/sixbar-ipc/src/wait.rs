//! Waiting for the next frame: block in a WaitSet, spin, or spin briefly and then block.

use crate::{IpcError, Rx, Service, Wire};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{
    CallbackProgression, SignalHandlingMode, WaitSet, WaitSetBuilder, WaitSetGuard,
};
use iceoryx2::waitset::WaitSetRunResult;
use std::time::Duration;

/// How a receiving side waits for its peer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum WaitMode {
    /// Sleep in an iceoryx2 WaitSet until the peer's notifier fires (no CPU while waiting).
    #[default]
    Event,
    /// Poll the subscriber in a tight loop (lowest latency, burns a core).
    BusyPoll,
    /// Poll the listener for up to [`HYBRID_SPIN`], then sleep in the WaitSet as `Event` does:
    /// a peer that answers within that time is seen without a sleep and a wake-up (about
    /// 130-200 us per round trip on the project's VM), one that does not costs no CPU after it.
    Hybrid,
}

/// How long [`WaitMode::Hybrid`] polls before it sleeps: longer than the plant's step at the
/// default 0.125 ms physics step (about 60-90 us per 1 ms period), short against the period.
pub const HYBRID_SPIN: Duration = Duration::from_micros(200);

impl std::str::FromStr for WaitMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "event" | "waitset" => Ok(Self::Event),
            "busy-poll" | "busy" => Ok(Self::BusyPoll),
            "hybrid" => Ok(Self::Hybrid),
            _ => Err(format!(
                "unknown wait mode {s:?} (event, busy-poll, hybrid)"
            )),
        }
    }
}

/// Creates a WaitSet without iceoryx2's signal handling (the processes handle SIGINT/SIGTERM
/// themselves).
pub fn new_waitset() -> Result<WaitSet<Service>, IpcError> {
    WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Service>()
        .map_err(|e| IpcError::iox("creating a WaitSet", e))
}

/// Waits for the listener of one [`Rx`].
///
/// Usage: drain the receiver; if what you need is not there, [`Waiter::wait`] and drain again.
/// Notifications are consumed before draining, so a frame that arrives during the drain still
/// wakes the next wait (no lost wake-ups).
pub struct Waiter<'a> {
    mode: WaitMode,
    listener: &'a Listener<Service>,
    waitset: Option<(&'a WaitSet<Service>, WaitSetGuard<'a, 'a, Service>)>,
}

impl<'a> Waiter<'a> {
    /// A waiter on `rx`. In [`WaitMode::Event`] and [`WaitMode::Hybrid`] the listener is
    /// attached to `waitset`.
    pub fn new<T: Wire>(
        rx: &'a Rx<T>,
        waitset: &'a WaitSet<Service>,
        mode: WaitMode,
    ) -> Result<Self, IpcError> {
        let listener = rx.listener();
        let waitset = match mode {
            WaitMode::Event | WaitMode::Hybrid => {
                let guard = waitset
                    .attach_notification(listener)
                    .map_err(|e| IpcError::iox("attaching a listener to the WaitSet", e))?;
                Some((waitset, guard))
            }
            WaitMode::BusyPoll => None,
        };
        Ok(Self {
            mode,
            listener,
            waitset,
        })
    }

    /// The mode.
    pub fn mode(&self) -> WaitMode {
        self.mode
    }

    /// Event mode: blocks until a notification arrives or `timeout` passes, then consumes the
    /// notifications. Hybrid mode: the same after polling the listener for up to
    /// [`HYBRID_SPIN`] (returning as soon as a notification is there). Busy-poll mode: returns
    /// at once (after a spin-loop hint). Either way the caller drains its receiver next. A
    /// signal (EINTR) also returns early.
    pub fn wait(&self, timeout: Duration) -> Result<(), IpcError> {
        if self.mode == WaitMode::Hybrid {
            let start = std::time::Instant::now();
            let spin = HYBRID_SPIN.min(timeout);
            loop {
                if self.consume()? > 0 {
                    return Ok(());
                }
                let waited = start.elapsed();
                if waited >= spin {
                    return self.block(timeout.saturating_sub(waited));
                }
                std::hint::spin_loop();
            }
        }
        self.block(timeout)
    }

    fn block(&self, timeout: Duration) -> Result<(), IpcError> {
        match &self.waitset {
            None => {
                std::hint::spin_loop();
                Ok(())
            }
            Some((ws, _guard)) => {
                let result = ws
                    .wait_and_process_once_with_timeout(|_| CallbackProgression::Stop, timeout)
                    .map_err(|e| IpcError::iox("waiting in the WaitSet", e))?;
                if result == WaitSetRunResult::TerminationRequest {
                    return Err(IpcError::Terminated);
                }
                self.consume()?;
                Ok(())
            }
        }
    }

    /// Consumes the pending notifications without blocking; how many there were.
    fn consume(&self) -> Result<u64, IpcError> {
        self.listener
            .try_wait(|_| {})
            .map_err(|e| IpcError::iox("consuming events", e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wait_modes_parse_and_unknown_ones_are_refused() {
        assert_eq!("event".parse(), Ok(WaitMode::Event));
        assert_eq!("busy-poll".parse(), Ok(WaitMode::BusyPoll));
        assert_eq!("hybrid".parse(), Ok(WaitMode::Hybrid));
        let e = "spin".parse::<WaitMode>().unwrap_err();
        assert!(e.contains("hybrid"), "{e}");
    }
}
