//! Run logs of the sixbar stack.
//!
//! A log is a [`Header`] (format version, robot parameters, gait table, string law, time step,
//! tool version, and free-form extras) followed by postcard-encoded [`Entry`] frames, each
//! COBS-stuffed with a CRC-32 and a zero delimiter (layout in [`format`]). A crash loses at most
//! the frame being written; a corrupted frame is found, reported with its index and byte offset,
//! and the records before it are kept.
//!
//! * [`Recorder`]: records from a control loop without ever blocking it (background thread,
//!   bounded channel, losses counted and marked in the log).
//! * [`LogWriter`]: the same format, written synchronously.
//! * [`LogReader`] / [`read_log`]: reading back, stopping at or skipping over damage.
//!
//! Everything is generic over the record type `T: Serialize + DeserializeOwned`; the record of a
//! sixbar run lives in [`run`].
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod capture;
pub mod export;
pub mod format;
pub mod metrics;
mod reader;
mod recorder;
pub mod replay;
#[cfg(feature = "report")]
pub mod report;
pub mod run;
pub mod series;
pub mod synthetic;
mod writer;

pub use format::{Entry, FORMAT_VERSION, FrameFault, Header, Summary};
pub use reader::{FrameError, Gap, Log, LogReader, OnDamage, ReadError, read_log, read_log_from};
pub use recorder::{RecordStats, Recorder, RecorderConfig};
pub use writer::LogWriter;

use std::path::PathBuf;

/// Why recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The log file could not be created.
    #[error("cannot create log {}", path.display())]
    Create {
        /// The path that was asked for.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Writing to the log failed (disk full, I/O error).
    #[error("writing the log")]
    Io(#[from] std::io::Error),
    /// A record could not be encoded.
    #[error("encoding a log frame: {0}")]
    Encode(String),
    /// The writer thread panicked.
    #[error("the recorder thread panicked")]
    WriterPanicked,
    /// The recorder was already closed.
    #[error("the recorder is already closed")]
    Closed,
}
