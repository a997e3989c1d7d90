//! postcard encoding and decoding of every frame, for byte links (UART, CAN-FD, logs): time per
//! frame and encoded size next to the in-memory (shared memory) size.
//!
//! The frames are filled with realistic values (a mid-gait sensor frame, a telemetry frame of
//! the resting robot), because postcard's varint integers make the size depend on the values;
//! floats are always 4 or 8 bytes.

use crate::stats::{Entry, Kind, latency_histogram, record};
use serde::Serialize;
use serde::de::DeserializeOwned;
use sixbar_hal::{BankCommand, BankReadings};
use sixbar_msgs::{
    ActuatorCommandFrame, ControllerFault, ControllerStateCode, Frame, NODE_COUNT, OperatorCode,
    OperatorFrame, SensorFrame, TelemetryFrame,
};
use std::hint::black_box;
use std::time::Instant;

/// Size of one frame in memory and encoded.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct FrameSize {
    /// The frame's type name, e.g. `sixbar::SensorFrame`.
    pub frame: String,
    /// `size_of` the `#[repr(C)]` frame (what shared memory carries).
    pub memory_bytes: usize,
    /// postcard's encoding of the sample frame.
    pub postcard_bytes: usize,
}

/// Why a frame did not survive encoding.
#[derive(Debug, thiserror::Error)]
pub enum SerializationError {
    /// postcard failed (a buffer too small, or a decoding error).
    #[error("postcard, {frame}: {error}")]
    Postcard {
        /// The frame's type name.
        frame: &'static str,
        /// postcard's error.
        error: postcard::Error,
    },
    /// The decoded frame differs from the encoded one.
    #[error("postcard round trip changed a {0}")]
    Mismatch(&'static str),
}

/// Large enough for every frame (the telemetry frame encodes to about its 1384-byte size).
const BUFFER: usize = 4096;

/// A command frame in the middle of the gait.
pub fn sample_command() -> ActuatorCommandFrame {
    let cmd = BankCommand {
        target_length_m: [0.18, 0.2112, 0.2599, 0.18, 0.2345, 0.18],
    };
    ActuatorCommandFrame::track(0x5eed_1234, 12_345, 12_344, 12_344_000, 1_000, &cmd)
        .with_state(ControllerStateCode::Running, ControllerFault::None)
}

/// A sensor frame answering [`sample_command`].
pub fn sample_sensor() -> SensorFrame {
    let mut r = BankReadings {
        time_us: 12_345_000,
        ground_contact: 0b0000_1100_0010,
        ..BankReadings::default()
    };
    for (i, a) in r.actuators.iter_mut().enumerate() {
        a.length_m = 0.18 + 0.0137 * i as f32;
        a.force_n = -41.5 + 3.25 * i as f32;
    }
    r.imu.orientation_wxyz = [0.995, 0.05, -0.08, 0.01];
    r.imu.angular_rate_rad_s = [0.012, -0.3, 0.04];
    r.imu.specific_force_m_s2 = [0.1, -0.2, 9.81];
    SensorFrame::new(0x0bad_cafe, 12_346, 12_345, &r)
}

/// A telemetry frame with every field populated.
pub fn sample_telemetry() -> TelemetryFrame {
    let mut t = TelemetryFrame::new(0x0bad_cafe, 12_346);
    t.time_us = 12_345_000;
    t.answers_sequence = 12_345;
    t.commands_applied = 12_345;
    for i in 0..NODE_COUNT {
        let f = i as f64;
        t.node_position_m[i] = [0.1 * f - 0.55, 0.07 * f - 0.3, 0.02 + 0.031 * f];
        t.node_velocity_m_s[i] = [1e-3 * f, -2e-3 * f, 5e-4];
        t.contact_normal_n[i] = if i % 4 == 0 { 6.6 } else { 0.0 };
        t.contact_friction_n[i] = [0.01 * f, -0.02 * f, 0.0];
    }
    t.center_of_mass_m = [0.012, -0.004, 0.19];
    t.center_of_mass_velocity_m_s = [0.004, 0.0001, 0.0];
    t.bar_length_m = [0.18, 0.2112, 0.2599, 0.18, 0.2345, 0.18];
    t.actuator_force_n = [-40.0, -38.5, -44.0, -40.2, -39.9, -41.1];
    t.string_tension_n = core::array::from_fn(|k| 12.0 + k as f64 / 7.0);
    t.kinetic_energy_j = 1.5e-4;
    t.potential_energy_j = 10.4;
    t.ground_contact = 0b0000_1100_0010;
    t
}

/// An operator frame.
pub fn sample_operator() -> OperatorFrame {
    OperatorFrame::new(0x0000_c7a1, 3, OperatorCode::Pause)
}

/// Times `batches` batches of `batch_len` encodes and decodes of `frame`; returns the two
/// entries (`postcard-encode-<name>`, `postcard-decode-<name>`) and the size.
fn measure_frame<T>(
    name: &str,
    frame: &T,
    batches: u64,
    batch_len: u32,
) -> Result<(Entry, Entry, FrameSize), SerializationError>
where
    T: Frame + Serialize + DeserializeOwned + PartialEq,
{
    let err = |error| SerializationError::Postcard {
        frame: T::TYPE_NAME,
        error,
    };
    let mut buf = [0u8; BUFFER];
    let used = postcard::to_slice(frame, &mut buf).map_err(err)?.len();
    let back: T = postcard::from_bytes(&buf[..used]).map_err(err)?;
    if back != *frame {
        return Err(SerializationError::Mismatch(T::TYPE_NAME));
    }
    let n = u64::from(batch_len.max(1));
    let (mut enc, mut dec) = (latency_histogram(), latency_histogram());
    for _ in 0..batches {
        let t0 = Instant::now();
        for _ in 0..n {
            let out = postcard::to_slice(black_box(frame), black_box(&mut buf[..])).map_err(err)?;
            black_box(out.len());
        }
        record(&mut enc, t0.elapsed().as_nanos() as u64 / n);
        let t0 = Instant::now();
        for _ in 0..n {
            let f: T = postcard::from_bytes(black_box(&buf[..used])).map_err(err)?;
            black_box(&f);
        }
        record(&mut dec, t0.elapsed().as_nanos() as u64 / n);
    }
    Ok((
        Entry::from_histogram(format!("postcard-encode-{name}"), Kind::Serialization, &enc),
        Entry::from_histogram(format!("postcard-decode-{name}"), Kind::Serialization, &dec),
        FrameSize {
            frame: T::TYPE_NAME.to_owned(),
            memory_bytes: core::mem::size_of::<T>(),
            postcard_bytes: used,
        },
    ))
}

/// Encode/decode times (batch means, nanoseconds per frame) and sizes of the command, sensor,
/// telemetry and operator frames.
pub fn measure(
    batches: u64,
    batch_len: u32,
) -> Result<(Vec<Entry>, Vec<FrameSize>), SerializationError> {
    let mut entries = Vec::new();
    let mut sizes = Vec::new();
    let mut push = |(e, d, s): (Entry, Entry, FrameSize)| {
        entries.push(e);
        entries.push(d);
        sizes.push(s);
    };
    push(measure_frame(
        "command",
        &sample_command(),
        batches,
        batch_len,
    )?);
    push(measure_frame(
        "sensor",
        &sample_sensor(),
        batches,
        batch_len,
    )?);
    push(measure_frame(
        "telemetry",
        &sample_telemetry(),
        batches,
        batch_len,
    )?);
    push(measure_frame(
        "operator",
        &sample_operator(),
        batches,
        batch_len,
    )?);
    Ok((entries, sizes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_entries_of_every_frame() {
        let (entries, sizes) = measure(20, 8).unwrap();
        assert_eq!(entries.len(), 8);
        assert!(
            entries
                .iter()
                .all(|e| e.samples == 20 && e.max_ns >= e.p50_ns)
        );
        let frames: Vec<_> = sizes.iter().map(|s| s.frame.as_str()).collect();
        assert_eq!(
            frames,
            [
                "sixbar::ActuatorCommandFrame",
                "sixbar::SensorFrame",
                "sixbar::TelemetryFrame",
                "sixbar::OperatorFrame"
            ]
        );
        assert_eq!(
            sizes.iter().map(|s| s.memory_bytes).collect::<Vec<_>>(),
            [64, 144, 1384, 24]
        );
        // the command frame's integers are varints: smaller than its 64 bytes with padding
        assert!(sizes[0].postcard_bytes < 64, "{sizes:?}");
        // 6 + 6 + 4 + 3 + 3 f32 = 88 bytes of floats in the sensor frame, plus varints
        assert!(
            sizes[1].postcard_bytes >= 88 && sizes[1].postcard_bytes < 144,
            "{sizes:?}"
        );
        // floats dominate telemetry: 164 f64 = 1312 bytes
        assert!(sizes[2].postcard_bytes >= 1312, "{sizes:?}");
    }
}
