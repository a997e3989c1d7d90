//! Reading a log back, up to (or past) any damage.

use crate::format::{
    DELIMITER, Entry, FORMAT_VERSION, FrameFault, Header, MAGIC, Summary, decode_frame,
};
use serde::de::DeserializeOwned;
use std::fmt;
use std::fs::File;
use std::io::{self, BufRead, BufReader};
use std::marker::PhantomData;
use std::path::Path;

/// A damaged frame: where it is and what is wrong with it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FrameError {
    /// Frame index in the file (0 is the header, 1 the first entry).
    pub frame: u64,
    /// Byte offset of the frame's first byte from the start of the file.
    pub offset: u64,
    /// Good records read before this frame.
    pub records_before: u64,
    /// What is wrong.
    pub fault: FrameFault,
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "frame {} at byte offset {} (after {} good records): {}",
            self.frame, self.offset, self.records_before, self.fault
        )
    }
}

impl std::error::Error for FrameError {}

/// Why a log could not be opened at all.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read.
    #[error(transparent)]
    Io(#[from] io::Error),
    /// The file does not start with [`MAGIC`].
    #[error("not a sixbar log (the file does not start with the log magic)")]
    NotALog,
    /// The header frame is damaged or not valid JSON of a [`Header`].
    #[error("unreadable log header: {0}")]
    Header(String),
    /// Written by a newer, incompatible layout.
    #[error("log format version {found} is not supported (this tool reads version {supported})")]
    UnsupportedVersion {
        /// Version in the header.
        found: u32,
        /// Version this crate reads.
        supported: u32,
    },
}

/// Streams the entries of a log. Each call to [`next`](Iterator::next) reads one frame; a damaged
/// frame yields an `Err` and the reader carries on at the next delimiter, so the caller chooses
/// whether to stop at the first damage or to skip over it.
pub struct LogReader<R, T> {
    input: R,
    header: Header,
    offset: u64,
    frame: u64,
    records: u64,
    buf: Vec<u8>,
    finished: bool,
    _record: PhantomData<fn() -> T>,
}

impl<T: DeserializeOwned> LogReader<BufReader<File>, T> {
    /// Opens a log file and reads its header.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, ReadError> {
        Self::new(BufReader::with_capacity(1 << 16, File::open(path)?))
    }
}

impl<R: BufRead, T: DeserializeOwned> LogReader<R, T> {
    /// Reads the magic and the header from `input`.
    pub fn new(mut input: R) -> Result<Self, ReadError> {
        let mut magic = [0u8; MAGIC.len()];
        match input.read_exact(&mut magic) {
            Ok(()) if &magic == MAGIC => {}
            Ok(()) => return Err(ReadError::NotALog),
            Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => return Err(ReadError::NotALog),
            Err(e) => return Err(e.into()),
        }
        let mut buf = Vec::new();
        let n = input.read_until(DELIMITER, &mut buf)?;
        if n == 0 || buf.last() != Some(&DELIMITER) {
            return Err(ReadError::Header(format!(
                "{}",
                FrameFault::Truncated { bytes: n }
            )));
        }
        buf.pop();
        let payload = decode_frame(&mut buf).map_err(|f| ReadError::Header(f.to_string()))?;
        let header: Header =
            serde_json::from_slice(payload).map_err(|e| ReadError::Header(e.to_string()))?;
        if header.format_version != FORMAT_VERSION {
            return Err(ReadError::UnsupportedVersion {
                found: header.format_version,
                supported: FORMAT_VERSION,
            });
        }
        header.validate().map_err(ReadError::Header)?;
        Ok(Self {
            input,
            header,
            offset: (MAGIC.len() + n) as u64,
            frame: 1,
            records: 0,
            buf,
            finished: false,
            _record: PhantomData,
        })
    }

    /// The run's header.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// Byte offset of the next frame.
    pub fn offset(&self) -> u64 {
        self.offset
    }

    fn read_frame(&mut self) -> Option<Result<Entry<T>, FrameError>> {
        if self.finished {
            return None;
        }
        self.buf.clear();
        let n = match self.input.read_until(DELIMITER, &mut self.buf) {
            Ok(0) => {
                self.finished = true;
                return None;
            }
            Ok(n) => n,
            Err(e) => {
                self.finished = true;
                return Some(Err(
                    self.error(FrameFault::Decode(format!("read error: {e}")))
                ));
            }
        };
        let result = if self.buf.last() != Some(&DELIMITER) {
            self.finished = true;
            Err(FrameFault::Truncated { bytes: n })
        } else {
            self.buf.pop();
            decode_frame(&mut self.buf).and_then(|payload| {
                match postcard::take_from_bytes::<Entry<T>>(payload) {
                    Ok((entry, [])) => Ok(entry),
                    Ok((_, rest)) => Err(FrameFault::Decode(format!(
                        "{} unexpected trailing bytes",
                        rest.len()
                    ))),
                    // postcard's "Serde Deserialization Error" says nothing to a reader
                    Err(postcard::Error::SerdeDeCustom) => Err(FrameFault::Decode(
                        "a field holds a value its record type does not have (e.g. an unknown \
                         variant)"
                            .into(),
                    )),
                    Err(e) => Err(FrameFault::Decode(e.to_string())),
                }
            })
        };
        let result = result.map_err(|fault| self.error(fault));
        if let Ok(Entry::Record(_)) = result {
            self.records += 1;
        }
        self.offset += n as u64;
        self.frame += 1;
        Some(result)
    }

    fn error(&self, fault: FrameFault) -> FrameError {
        FrameError {
            frame: self.frame,
            offset: self.offset,
            records_before: self.records,
            fault,
        }
    }
}

impl<R: BufRead, T: DeserializeOwned> Iterator for LogReader<R, T> {
    type Item = Result<Entry<T>, FrameError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.read_frame()
    }
}

/// What [`read_log`] does at a damaged frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum OnDamage {
    /// Keep what was read before the damage and stop (the safe default: a record after a gap of
    /// unknown size cannot be trusted for a bit-exact replay).
    #[default]
    Stop,
    /// Report the damaged frame and continue with the next good one.
    Skip,
}

/// Records missing at one point of the stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Gap {
    /// Index in [`Log::records`] of the first record after the gap.
    pub before_record: usize,
    /// Records missing (counted by the recorder), or `None` where a damaged frame was skipped.
    pub count: Option<u64>,
}

/// A whole log in memory.
#[derive(Clone, Debug)]
pub struct Log<T> {
    /// The run's header.
    pub header: Header,
    /// Every record that was read, in order.
    pub records: Vec<T>,
    /// Where records are missing: recorder overflows and skipped damaged frames.
    pub gaps: Vec<Gap>,
    /// The end frame, if the log was closed cleanly.
    pub end: Option<Summary>,
    /// Damaged frames met (at most one with [`OnDamage::Stop`]).
    pub damage: Vec<FrameError>,
    /// Bytes of the file that were read.
    pub bytes: u64,
    /// Reading stopped at a damaged frame ([`OnDamage::Stop`]): what follows it, the end frame
    /// included, was not read.
    pub stopped_at_damage: bool,
}

impl<T> Log<T> {
    /// Whether the log was closed cleanly, has no damage and no lost records, and its end
    /// frame counts what was read: the whole run. `sixbar replay`, `export` and `report`
    /// process what there is and then exit with status 4 when it is not.
    pub fn is_complete(&self) -> bool {
        self.end.is_some()
            && self.damage.is_empty()
            && self.gaps.is_empty()
            && self.end_mismatch().is_none()
    }

    /// Where the end frame's counts disagree with what was read, in words; `None` without an
    /// end frame or with damaged frames (whose content is unknown, so the counts cannot be
    /// compared).
    pub fn end_mismatch(&self) -> Option<String> {
        let end = self.end?;
        if !self.damage.is_empty() {
            return None;
        }
        let mut lines = Vec::new();
        let read = self.records.len() as u64;
        if end.records != read {
            lines.push(format!(
                "the end frame counts {} records but the log holds {read}",
                end.records
            ));
        }
        let lost = self.lost_records();
        if end.lost != lost {
            lines.push(format!(
                "the end frame counts {} lost records but the log's lost markers add up to {lost}",
                end.lost
            ));
        }
        (!lines.is_empty()).then(|| lines.join("; "))
    }

    /// Records lost by the recorder (excluding damaged frames, whose content is unknown).
    pub fn lost_records(&self) -> u64 {
        self.gaps.iter().filter_map(|g| g.count).sum()
    }

    /// A one-paragraph account of everything that is not right with the log, or `None`.
    pub fn problems(&self) -> Option<String> {
        // the first few places; a log of nothing but damage would otherwise be one line of
        // every frame
        const LISTED: usize = 5;
        let mut lines = Vec::new();
        for d in self.damage.iter().take(LISTED) {
            lines.push(format!("damaged {d}"));
        }
        if self.damage.len() > LISTED {
            lines.push(format!(
                "and {} more damaged frames",
                self.damage.len() - LISTED
            ));
        }
        let lost = self.lost_records();
        if lost > 0 {
            let places = self.gaps.iter().filter(|g| g.count.is_some()).count();
            lines.push(format!(
                "{lost} records were lost by the recorder (queue full) in {places} places"
            ));
        }
        if let Some(m) = self.end_mismatch() {
            lines.push(m);
        }
        let truncated = self
            .damage
            .iter()
            .any(|d| matches!(d.fault, FrameFault::Truncated { .. }));
        if self.end.is_none() && self.stopped_at_damage && !truncated {
            lines.push(
                "reading stopped there: the frames after the damage, and whether the log ends \
                 cleanly, were not read (`sixbar export --skip-damaged` reads past it)"
                    .to_owned(),
            );
        } else if self.end.is_none() && !truncated {
            lines.push("the log has no end frame (the run did not finish cleanly)".to_owned());
        }
        if lines.is_empty() {
            None
        } else {
            Some(lines.join("; "))
        }
    }
}

/// Reads a whole log file: every record up to the first damage ([`OnDamage::Stop`]) or past all
/// damage ([`OnDamage::Skip`]). Only an unreadable file or header is an `Err`; damage in the
/// frames is reported in [`Log::damage`].
pub fn read_log<T: DeserializeOwned>(
    path: impl AsRef<Path>,
    on_damage: OnDamage,
) -> Result<Log<T>, ReadError> {
    read_log_from(LogReader::open(path)?, on_damage)
}

/// [`read_log`] from an open reader.
pub fn read_log_from<R: BufRead, T: DeserializeOwned>(
    mut reader: LogReader<R, T>,
    on_damage: OnDamage,
) -> Result<Log<T>, ReadError> {
    let mut log = Log {
        header: reader.header().clone(),
        records: Vec::new(),
        gaps: Vec::new(),
        end: None,
        damage: Vec::new(),
        bytes: 0,
        stopped_at_damage: false,
    };
    while let Some(item) = reader.next() {
        match item {
            Ok(Entry::Record(r)) => log.records.push(r),
            Ok(Entry::Lost { count }) => log.gaps.push(Gap {
                before_record: log.records.len(),
                count: Some(count),
            }),
            Ok(Entry::End(summary)) => {
                log.end = Some(summary);
                let end_offset = reader.offset();
                let mut rest = 0u64;
                let mut scratch = [0u8; 4096];
                loop {
                    match reader.input.read(&mut scratch) {
                        Ok(0) => break,
                        Ok(n) => rest += n as u64,
                        Err(e) => return Err(e.into()),
                    }
                }
                if rest > 0 {
                    log.damage.push(FrameError {
                        frame: reader.frame,
                        offset: end_offset,
                        records_before: reader.records,
                        fault: FrameFault::Decode(format!("{rest} bytes after the end frame")),
                    });
                }
                reader.offset += rest;
                break;
            }
            Err(e) => {
                let truncated = matches!(e.fault, FrameFault::Truncated { .. });
                log.damage.push(e);
                if on_damage == OnDamage::Stop {
                    log.stopped_at_damage = true;
                    break;
                }
                if !truncated {
                    log.gaps.push(Gap {
                        before_record: log.records.len(),
                        count: None,
                    });
                }
            }
        }
    }
    log.bytes = reader.offset();
    Ok(log)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::encode_frame;

    /// A log of `records` u32 records, `lost` markers as given, and `end` as its end frame.
    fn log_bytes(records: u32, lost: &[u64], end: Summary) -> Vec<u8> {
        let mut out = MAGIC.to_vec();
        encode_frame(&serde_json::to_vec(&Header::default()).unwrap(), &mut out);
        let mut entries: Vec<Entry<u32>> = (0..records).map(Entry::Record).collect();
        entries.extend(lost.iter().map(|&count| Entry::Lost { count }));
        entries.push(Entry::End(end));
        for e in &entries {
            encode_frame(&postcard::to_allocvec(e).unwrap(), &mut out);
        }
        out
    }

    fn read(bytes: &[u8]) -> Log<u32> {
        read_log_from(LogReader::new(bytes).unwrap(), OnDamage::Stop).unwrap()
    }

    #[test]
    fn an_end_frame_that_disagrees_with_the_log_is_reported() {
        let good = read(&log_bytes(
            4,
            &[3],
            Summary {
                records: 4,
                lost: 3,
            },
        ));
        assert_eq!(good.end_mismatch(), None);
        assert!(good.problems().unwrap().contains("3 records were lost"));

        let more = read(&log_bytes(
            4,
            &[],
            Summary {
                records: 5000,
                lost: 0,
            },
        ));
        assert!(!more.is_complete());
        let p = more.problems().unwrap();
        assert!(
            p.contains("the end frame counts 5000 records but the log holds 4"),
            "{p}"
        );

        let lost = read(&log_bytes(
            4,
            &[],
            Summary {
                records: 4,
                lost: 7,
            },
        ));
        assert!(!lost.is_complete());
        let p = lost.problems().unwrap();
        assert!(
            p.contains(
                "the end frame counts 7 lost records but the log's lost markers add up to 0"
            ),
            "{p}"
        );
    }
}
