//! The on-disk layout of a run log.
//!
//! ```text
//! file    := MAGIC frame(header) frame(entry)*
//! frame   := cobs(payload ‖ crc32_le(payload)) 0x00
//! header  := JSON of [`Header`]                      (self-describing, so it can grow)
//! entry   := postcard of [`Entry<T>`]                (compact, one per record)
//! ```
//!
//! COBS ("consistent overhead byte stuffing") removes every zero byte from the frame body, so the
//! single `0x00` after each frame is an unambiguous delimiter: a reader can always find where the
//! next frame starts, whatever happened to the previous one. The CRC-32 (IEEE) over the payload
//! tells a damaged frame from a good one. Together they give the two properties a crash log needs:
//! a truncated tail loses only the frame that was being written, and a corrupted frame in the
//! middle is detected, reported with its index and byte offset, and can be skipped.

use serde::{Deserialize, Serialize};
use sixbar_model::RobotParams;
use std::collections::BTreeMap;
use std::fmt;

/// The first bytes of every log (no zero byte, so it can never be mistaken for a delimiter).
pub const MAGIC: &[u8; 11] = b"sixbar-log\n";

/// Version of the frame layout and of the entry encoding. A reader refuses a log with a newer
/// major layout; fields added to [`Header`] do not change it (they are optional in JSON).
pub const FORMAT_VERSION: u32 = 1;

/// Frame delimiter (the one byte COBS never leaves inside a frame).
pub const DELIMITER: u8 = 0x00;

/// Length of the CRC-32 that follows every payload.
pub const CRC_LEN: usize = 4;

/// What a log says about the run that produced it. Encoded as JSON so that a later tool version
/// can add fields (missing ones take their `Default`) and an older reader ignores the ones it does
/// not know.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Header {
    /// Layout version, [`FORMAT_VERSION`] when written by this crate.
    pub format_version: u32,
    /// Program and version that wrote the log, e.g. `"sixbar 0.1.0"`.
    pub tool: String,
    /// Which command produced the run (`"simulate"`, `"demo"`, ...).
    pub source: String,
    /// Robot parameters (Table 3 in SI units, or the `--robot` file).
    pub robot: RobotParams,
    /// The gait table in the paper's `+ - 0` text form (Table 4 by default).
    pub gait_table: String,
    /// The string law of the plant (`"bidirectional"` or `"tension-only"`).
    pub string_law: String,
    /// Physics time step (s).
    pub dt_s: f64,
    /// Control period (microseconds).
    pub control_period_us: u64,
    /// The convex-hull face the robot was put down on (0-based node indices), if chosen.
    pub rest_face: Option<[usize; 3]>,
    /// Reference heading of the run's metrics (rad from +x towards +y): the line that "along
    /// heading" and the lateral drift are measured against (`--heading`, or the rolling gait's
    /// goal direction). Absent when the run had none (the metrics then use the net direction of
    /// travel) and in logs written before it was recorded; not written when absent, so such
    /// headers are unchanged.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub metrics_heading_rad: Option<f64>,
    /// Anything else a writer wants to keep with the run (controller configuration, instance
    /// name, command line, ...). Readers ignore keys they do not know.
    pub extra: BTreeMap<String, serde_json::Value>,
}

impl Header {
    /// Checks what the readers compute with: the robot ([`RobotParams::validate`]), the string
    /// law and the step (where recorded), the rest face. A header that passes its checksum can still
    /// carry values no writer of this crate produces (edited, or from a foreign tool); they are
    /// refused here instead of turning into `inf` in a report.
    pub fn validate(&self) -> Result<(), String> {
        self.robot
            .validate()
            .map_err(|e| format!("the header's robot is invalid: {e}"))?;
        // empty and 0: not recorded (the defaults)
        // empty in logs from before the string law was recorded
        if !self.string_law.is_empty()
            && self.string_law.parse::<sixbar_model::StringLaw>().is_err()
        {
            return Err(format!(
                "unknown string law {:?} in the header",
                self.string_law
            ));
        }
        if !(self.dt_s.is_finite() && self.dt_s >= 0.0) {
            return Err(format!(
                "the header's physics step {} s is not valid",
                self.dt_s
            ));
        }
        if let Some(f) = self.rest_face
            && (f.iter().any(|&n| n >= sixbar_model::NODE_COUNT)
                || f[0] == f[1]
                || f[1] == f[2]
                || f[0] == f[2])
        {
            return Err(format!(
                "the header's rest face {f:?} is not three distinct nodes 0..12"
            ));
        }
        if let Some(h) = self.metrics_heading_rad
            && !h.is_finite()
        {
            return Err(format!(
                "the header's metrics heading {h} rad is not a finite number"
            ));
        }
        Ok(())
    }
}

impl Default for Header {
    fn default() -> Self {
        Self {
            format_version: FORMAT_VERSION,
            tool: String::new(),
            source: String::new(),
            robot: RobotParams::default(),
            gait_table: String::new(),
            string_law: String::new(),
            dt_s: 0.0,
            control_period_us: 0,
            rest_face: None,
            metrics_heading_rad: None,
            extra: BTreeMap::new(),
        }
    }
}

/// One frame after the header.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Entry<T> {
    /// A recorded item.
    Record(T),
    /// The recorder's queue was full (or its writer had stopped) and `count` records that the
    /// producer offered at this point of the stream were not written. Never silent: the gap is
    /// marked where it happened.
    Lost {
        /// Number of records missing here.
        count: u64,
    },
    /// The log was closed cleanly. A log without it ended by a crash or a kill.
    End(Summary),
}

/// Totals written into the [`Entry::End`] frame of a cleanly closed log.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Summary {
    /// Records written.
    pub records: u64,
    /// Records lost (sum of all [`Entry::Lost`] counts).
    pub lost: u64,
}

/// Appends one frame (`cobs(payload ‖ crc) 0x00`) for `payload` to `out`.
pub fn encode_frame(payload: &[u8], out: &mut Vec<u8>) {
    let mut body = Vec::with_capacity(payload.len() + CRC_LEN);
    body.extend_from_slice(payload);
    body.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
    let start = out.len();
    out.resize(start + cobs::max_encoding_length(body.len()), 0);
    let n = cobs::encode(&body, &mut out[start..]);
    out.truncate(start + n);
    out.push(DELIMITER);
}

/// Why one frame could not be read.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FrameFault {
    /// The file ends inside this frame (no delimiter): the tail of a crashed or killed run.
    Truncated {
        /// Bytes of the incomplete frame.
        bytes: usize,
    },
    /// The COBS stuffing is invalid (bytes were changed or lost inside the frame).
    BadStuffing,
    /// The frame is too short to hold a checksum.
    TooShort {
        /// Decoded length (bytes).
        bytes: usize,
    },
    /// The checksum does not match the payload.
    Checksum {
        /// CRC stored in the frame.
        stored: u32,
        /// CRC of the payload as read.
        computed: u32,
    },
    /// The payload passed the checksum but does not decode as an entry of the expected type
    /// (a log of another record type, or written by an incompatible version).
    Decode(String),
}

impl fmt::Display for FrameFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Truncated { bytes } => {
                write!(f, "truncated: the file ends {bytes} bytes into this frame")
            }
            Self::BadStuffing => f.write_str("invalid COBS stuffing (corrupted bytes)"),
            Self::TooShort { bytes } => {
                write!(f, "frame of {bytes} bytes is too short for its checksum")
            }
            Self::Checksum { stored, computed } => write!(
                f,
                "checksum mismatch (stored {stored:#010x}, computed {computed:#010x}): corrupted bytes"
            ),
            Self::Decode(e) => write!(f, "payload does not decode: {e}"),
        }
    }
}

/// Decodes one frame body (the bytes between two delimiters, delimiter excluded) in place and
/// returns the verified payload.
pub fn decode_frame(body: &mut [u8]) -> Result<&[u8], FrameFault> {
    let n = cobs::decode_in_place(body).map_err(|_| FrameFault::BadStuffing)?;
    if n < CRC_LEN {
        return Err(FrameFault::TooShort { bytes: n });
    }
    let (payload, crc) = body[..n].split_at(n - CRC_LEN);
    let stored = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
    let computed = crc32fast::hash(payload);
    if stored != computed {
        return Err(FrameFault::Checksum { stored, computed });
    }
    Ok(payload)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_metrics_heading_is_optional_and_absent_headers_are_unchanged() {
        let h = Header::default();
        let text = serde_json::to_string(&h).unwrap();
        assert!(!text.contains("metrics_heading_rad"), "{text}");
        // a header written before the field existed reads as "no heading"
        let old: Header = serde_json::from_str(&text).unwrap();
        assert_eq!(old.metrics_heading_rad, None);
        let with = Header {
            metrics_heading_rad: Some(std::f64::consts::FRAC_PI_2),
            ..Header::default()
        };
        let back: Header = serde_json::from_str(&serde_json::to_string(&with).unwrap()).unwrap();
        assert_eq!(back, with);
        let bad = Header {
            metrics_heading_rad: Some(f64::NAN),
            ..Header::default()
        };
        assert!(bad.validate().unwrap_err().contains("metrics heading"));
    }

    #[test]
    fn frames_have_no_inner_zero_and_round_trip() {
        let payloads: [&[u8]; 4] = [&[], &[0, 0, 0], &[1, 2, 0, 3], &[0xAB; 600]];
        for p in payloads {
            let mut out = Vec::new();
            encode_frame(p, &mut out);
            assert_eq!(*out.last().unwrap(), DELIMITER);
            let body_len = out.len() - 1;
            assert!(
                !out[..body_len].contains(&DELIMITER),
                "a zero byte inside the frame"
            );
            let mut body = out[..body_len].to_vec();
            assert_eq!(decode_frame(&mut body).unwrap(), p);
        }
    }

    #[test]
    fn a_flipped_bit_fails_the_checksum_or_the_stuffing() {
        let payload: Vec<u8> = (0u8..=200).collect();
        let mut out = Vec::new();
        encode_frame(&payload, &mut out);
        let body_len = out.len() - 1;
        for i in 0..body_len {
            for bit in 0..8 {
                let mut body = out[..body_len].to_vec();
                body[i] ^= 1 << bit;
                assert!(
                    decode_frame(&mut body).is_err(),
                    "flip of byte {i} bit {bit} undetected"
                );
            }
        }
    }

    #[test]
    fn header_json_tolerates_unknown_and_missing_fields() {
        let h: Header =
            serde_json::from_str(r#"{"tool":"sixbar 9.9","from_the_future":[1,2]}"#).unwrap();
        assert_eq!(h.tool, "sixbar 9.9");
        assert_eq!(h.format_version, FORMAT_VERSION);
        assert_eq!(h.robot, RobotParams::default());
    }
}
