//! Synchronous log writer: the building block of the [`Recorder`](crate::Recorder) thread, and
//! usable directly where blocking on I/O is fine (tests, conversions).

use crate::RecordError;
use crate::format::{Entry, Header, MAGIC, Summary, encode_frame};
use serde::Serialize;
use std::io::Write;

/// Writes a log to any [`Write`]: magic, header, then one frame per entry.
pub struct LogWriter<W: Write> {
    out: W,
    buf: Vec<u8>,
    payload: Vec<u8>,
    bytes: u64,
    summary: Summary,
}

impl<W: Write> LogWriter<W> {
    /// Writes the magic and the header frame.
    pub fn new(mut out: W, header: &Header) -> Result<Self, RecordError> {
        let json = serde_json::to_vec(header).map_err(|e| RecordError::Encode(e.to_string()))?;
        let mut buf = Vec::with_capacity(json.len() + 64);
        buf.extend_from_slice(MAGIC);
        encode_frame(&json, &mut buf);
        out.write_all(&buf)?;
        let bytes = buf.len() as u64;
        buf.clear();
        Ok(Self {
            out,
            buf,
            payload: Vec::new(),
            bytes,
            summary: Summary::default(),
        })
    }

    /// Appends one record.
    pub fn record<T: Serialize>(&mut self, record: &T) -> Result<(), RecordError> {
        self.entry(&Entry::Record(record))?;
        self.summary.records += 1;
        Ok(())
    }

    /// Marks `count` records as lost at this point of the stream (no-op for 0).
    pub fn lost(&mut self, count: u64) -> Result<(), RecordError> {
        if count == 0 {
            return Ok(());
        }
        self.entry(&Entry::<()>::Lost { count })?;
        self.summary.lost += count;
        Ok(())
    }

    fn entry<T: Serialize>(&mut self, entry: &Entry<T>) -> Result<(), RecordError> {
        self.payload.clear();
        let payload = std::mem::take(&mut self.payload);
        let payload =
            postcard::to_extend(entry, payload).map_err(|e| RecordError::Encode(e.to_string()))?;
        self.buf.clear();
        encode_frame(&payload, &mut self.buf);
        self.payload = payload;
        self.out.write_all(&self.buf)?;
        self.bytes += self.buf.len() as u64;
        Ok(())
    }

    /// Flushes buffered bytes to the underlying writer.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.out.flush()?;
        Ok(())
    }

    /// Bytes written so far, magic and header included.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// Records and losses written so far.
    pub fn summary(&self) -> Summary {
        self.summary
    }

    /// Writes the [`Entry::End`] frame, flushes, and returns the writer and the totals.
    pub fn finish(mut self) -> Result<(W, Summary, u64), RecordError> {
        let summary = self.summary;
        self.entry(&Entry::<()>::End(summary))?;
        self.out.flush()?;
        Ok((self.out, summary, self.bytes))
    }
}
