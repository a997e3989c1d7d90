//! The recorder: a writer thread behind a bounded channel, so that the control loop never waits
//! on the disk.
//!
//! [`Recorder::record`] is a `try_send`: it costs a move into the channel and never blocks.
//! When the channel is full (the disk, or the writer thread, cannot keep up) the record is not
//! queued; the recorder counts it, and the next record that does get through carries the count,
//! so the writer puts an [`Entry::Lost`](crate::Entry::Lost) marker at the exact place of the
//! gap. Losses are reported in [`RecordStats`], in the log's end frame and by the reader.

use crate::RecordError;
use crate::format::Header;
use crate::writer::LogWriter;
use crossbeam_channel::{Receiver, Sender, TryRecvError, TrySendError};
use serde::Serialize;
use std::fmt;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

/// Recorder settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RecorderConfig {
    /// Records the channel holds before new ones are counted as lost. The default (2^16) holds
    /// about 20 s of a 1 kHz run at three records per tick: far more than a disk stall lasts.
    pub capacity: usize,
    /// Size of the writer's I/O buffer (bytes). The writer also flushes whenever the channel
    /// runs empty, so a killed process loses at most this much plus the queue.
    pub buffer_bytes: usize,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        Self {
            capacity: 1 << 16,
            buffer_bytes: 1 << 16,
        }
    }
}

/// What the recorder did, returned by [`Recorder::finish`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordStats {
    /// The log file.
    pub path: PathBuf,
    /// Records offered to [`Recorder::record`].
    pub offered: u64,
    /// Records written to the log.
    pub written: u64,
    /// Records lost because the channel was full or the writer had failed.
    pub lost: u64,
    /// Size of the log (bytes).
    pub bytes: u64,
    /// Channel capacity (records).
    pub capacity: usize,
    /// Largest number of records seen waiting in the channel.
    pub peak_queue: usize,
}

impl fmt::Display for RecordStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "recorded {} records ({:.1} MB) to {}; {} lost (queue peak {} of {})",
            self.written,
            self.bytes as f64 / 1e6,
            self.path.display(),
            self.lost,
            self.peak_queue,
            self.capacity
        )
    }
}

enum Msg<T> {
    /// A record, preceded in the stream by `lost_before` records that did not fit.
    Record { lost_before: u64, record: T },
    /// End of the stream, preceded by `lost_before` lost records.
    Close { lost_before: u64 },
}

struct WriterReport {
    written: u64,
    bytes: u64,
    peak_queue: usize,
}

/// A log being recorded by a background thread. Dropping it finishes the log (flush, end frame,
/// join) but discards the result; call [`finish`](Self::finish) to see the statistics and errors.
pub struct Recorder<T: Serialize + Send + 'static> {
    tx: Option<Sender<Msg<T>>>,
    writer: Option<JoinHandle<Result<WriterReport, RecordError>>>,
    path: PathBuf,
    capacity: usize,
    offered: u64,
    lost: u64,
    pending_lost: u64,
}

impl<T: Serialize + Send + 'static> Recorder<T> {
    /// Creates (truncates) the log at `path`, writes its header synchronously, so that a bad path
    /// fails here and not later, and starts the writer thread.
    pub fn start(path: impl AsRef<Path>, header: &Header) -> Result<Self, RecordError> {
        Self::with_config(path, header, RecorderConfig::default())
    }

    /// [`start`](Self::start) with explicit settings.
    pub fn with_config(
        path: impl AsRef<Path>,
        header: &Header,
        config: RecorderConfig,
    ) -> Result<Self, RecordError> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(|source| RecordError::Create {
            path: path.clone(),
            source,
        })?;
        Self::spawn(
            file,
            header,
            config,
            path,
            // a device or a pipe (`/dev/null`, a FIFO) has nothing to sync (and says EINVAL)
            Box::new(|file: File| {
                if file.metadata()?.is_file() {
                    file.sync_all()
                } else {
                    Ok(())
                }
            }),
        )
    }

    /// Records into any byte sink (a pipe, a socket, a test double) instead of a file.
    pub fn to_writer<W: Write + Send + 'static>(
        out: W,
        header: &Header,
        config: RecorderConfig,
    ) -> Result<Self, RecordError> {
        Self::spawn(
            out,
            header,
            config,
            PathBuf::from("<writer>"),
            Box::new(|_| Ok(())),
        )
    }

    fn spawn<W: Write + Send + 'static>(
        out: W,
        header: &Header,
        config: RecorderConfig,
        path: PathBuf,
        make_durable: Box<dyn FnOnce(W) -> std::io::Result<()> + Send>,
    ) -> Result<Self, RecordError> {
        let out = BufWriter::with_capacity(config.buffer_bytes.max(1024), out);
        let log = LogWriter::new(out, header)?;
        let capacity = config.capacity.max(1);
        let (tx, rx) = crossbeam_channel::bounded(capacity);
        let writer = std::thread::Builder::new()
            .name("sixbar-recorder".into())
            .spawn(move || write_loop(log, rx, make_durable))?;
        Ok(Self {
            tx: Some(tx),
            writer: Some(writer),
            path,
            capacity,
            offered: 0,
            lost: 0,
            pending_lost: 0,
        })
    }

    /// Queues one record without blocking. Returns `false` if it was lost (channel full, or the
    /// writer stopped after an I/O error); the loss is counted and marked in the log.
    pub fn record(&mut self, record: T) -> bool {
        self.offered += 1;
        let Some(tx) = &self.tx else {
            self.lost += 1;
            return false;
        };
        match tx.try_send(Msg::Record {
            lost_before: self.pending_lost,
            record,
        }) {
            Ok(()) => {
                self.pending_lost = 0;
                true
            }
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.pending_lost += 1;
                self.lost += 1;
                false
            }
        }
    }

    /// Records offered so far.
    pub fn offered(&self) -> u64 {
        self.offered
    }

    /// Records lost so far.
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// Records waiting in the channel for the writer.
    pub fn queued(&self) -> usize {
        self.tx.as_ref().map_or(0, Sender::len)
    }

    /// The log file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Closes the log: waits for the queue to drain, writes the end frame, flushes and syncs the
    /// file, and joins the thread.
    pub fn finish(mut self) -> Result<RecordStats, RecordError> {
        self.close()
    }

    fn close(&mut self) -> Result<RecordStats, RecordError> {
        if let Some(tx) = self.tx.take() {
            // Blocking is fine here: the run is over. If the writer already failed the send
            // errors, and the join below returns the writer's error.
            let _ = tx.send(Msg::Close {
                lost_before: self.pending_lost,
            });
        }
        let report = match self.writer.take() {
            Some(handle) => handle.join().map_err(|_| RecordError::WriterPanicked)??,
            None => return Err(RecordError::Closed),
        };
        Ok(RecordStats {
            path: self.path.clone(),
            offered: self.offered,
            written: report.written,
            lost: self.lost,
            bytes: report.bytes,
            capacity: self.capacity,
            peak_queue: report.peak_queue,
        })
    }
}

impl<T: Serialize + Send + 'static> Drop for Recorder<T> {
    fn drop(&mut self) {
        if self.writer.is_some() {
            let _ = self.close();
        }
    }
}

fn write_loop<T: Serialize, W: Write>(
    mut log: LogWriter<BufWriter<W>>,
    rx: Receiver<Msg<T>>,
    make_durable: Box<dyn FnOnce(W) -> std::io::Result<()> + Send>,
) -> Result<WriterReport, RecordError> {
    let mut peak_queue = 0usize;
    let mut final_lost = 0;
    loop {
        let msg = match rx.try_recv() {
            Ok(m) => m,
            Err(TryRecvError::Empty) => {
                // Idle: push what we have to the OS so that a crash loses little.
                log.flush()?;
                match rx.recv() {
                    Ok(m) => m,
                    Err(_) => break, // producer dropped without Close (cannot happen via Drop)
                }
            }
            Err(TryRecvError::Disconnected) => break,
        };
        peak_queue = peak_queue.max(rx.len() + 1);
        match msg {
            Msg::Record {
                lost_before,
                record,
            } => {
                log.lost(lost_before)?;
                log.record(&record)?;
            }
            Msg::Close { lost_before } => {
                final_lost = lost_before;
                break;
            }
        }
    }
    log.lost(final_lost)?;
    let (out, summary, bytes) = log.finish()?;
    let out = out
        .into_inner()
        .map_err(|e| RecordError::Io(e.into_error()))?;
    make_durable(out)?;
    Ok(WriterReport {
        written: summary.records,
        bytes,
        peak_queue,
    })
}
