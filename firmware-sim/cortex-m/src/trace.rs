//! Processor-in-the-loop traces: the sensor readings the controller saw in a closed-loop host run
//! (`sixbar simulate --gait rolling`, controller and plant in lockstep), stored compactly and
//! losslessly, so that the same controller can be fed the same readings tick by tick on the
//! Cortex-M4F and its commands compared with the host's bit for bit.
//!
//! One file, two users: the firmware compiles it as `mod trace` (it decodes an embedded trace
//! and replays it), and the host generator `crates/sixbar-record/examples/pil_trace.rs` includes
//! it by path (it encodes a recorded run, and replays the result once on the host as well). So
//! the format, the scenario (which controller and gait a trace belongs to) and the replay loop
//! exist once. `no_std`, no allocator, no panicking paths (every read is checked).
//!
//! # Format (version 1, little-endian)
//!
//! | offset | size | field |
//! |---:|---:|---|
//! | 0 | 4 | magic `SXPT` |
//! | 4 | 2 | version (1) |
//! | 6 | 2 | flags: bit 0 early retraction, bit 1 overlapping actions |
//! | 8 | 8 | commanded heading (degrees, `f64`) |
//! | 16 | 8 | STEP window of one extension (us) |
//! | 24 | 8 | control period (us) |
//! | 32 | 8 | controller time of the `Start` command (us) |
//! | 40 | 4 | ticks in the trace |
//! | 44 | 4 | ticks between checkpoints (`E`) |
//! | 48 | 8 | the host's command digest over all ticks ([`CommandDigest`]) |
//! | 56 | 24 | the host gait's [`RollingStats`] at the end: actions, confirmed, unexpected, missed, early retractions, overlaps (`u32` each) |
//! | 80 | 4 | body length (bytes) |
//! | 84 | 8 n | checkpoints: the host's running digest after `E`, `2E`, .. `nE` ticks, `n = ticks / E` |
//! | | body | the ticks, bit stream (below) |
//! | | 8 | FNV-1a 64 of all bytes before it |
//!
//! # Body
//!
//! A bit stream (least significant bit of each byte first), per tick:
//!
//! * one bit: any *rare* channel changed; if set, four bits say which, each followed by its
//!   raw residual: tick time against `previous + period` (64-bit zigzag), the readings' own
//!   `time_us` offset from the tick time against the previous offset (64-bit zigzag), the six
//!   actuator status bytes XOR the previous ones (48 bits), the ground contact bits XOR the
//!   previous ones (16 bits);
//! * the 22 `f32` channels (`length_m` x6, `force_n` x6, IMU orientation x4, angular rate x3,
//!   specific force x3), each as the residual of its bit pattern against a linear prediction
//!   from the last two ticks (`2 b[k-1] - b[k-2]`, wrapping `u32` arithmetic, so any pattern,
//!   NaN and infinities included, round-trips exactly), zigzag-mapped and written as an
//!   adaptive Rice code (the parameter follows the running mean of the channel's residuals, as
//!   in LOCO-I/JPEG-LS; residuals too large for the code are escaped and stored raw).
//!
//! The stream ends with zero padding to a whole byte; the decoder checks that it used exactly
//! the body. Bar lengths and the orientation are smooth at 1 kHz and cost a few bits per value;
//! actuator forces and the IMU's rates and specific force carry the contact dynamics and cost
//! about 20 (measured per channel in `docs/embedded.md`).

use sixbar_control::{
    CommandDigest, ControllerConfig, Fnv1a, Goal, RollEvent, RollingConfig, RollingStats,
};
use sixbar_hal::{BAR_COUNT, BankCommand, BankReadings, Status};
use sixbar_model::RobotParams;

/// `SXPT`.
pub const MAGIC: [u8; 4] = *b"SXPT";
/// The format version this file reads and writes.
pub const VERSION: u16 = 1;
/// Bytes before the checkpoints.
pub const HEADER_LEN: usize = 84;
/// `f32` channels per tick.
const FLOATS: usize = 22;
/// Unary quotients of this length escape to a raw 32-bit value.
const ESCAPE_Q: u32 = 24;
/// Halve the Rice statistics after this many values (adapts to changing signals).
const RICE_RESET: u32 = 64;

const FLAG_EARLY_RETRACT: u16 = 1 << 0;
const FLAG_OVERLAP: u16 = 1 << 1;

/// What is wrong with a trace.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TraceError {
    /// Not a trace (wrong magic).
    BadMagic,
    /// Written by another version of this format.
    UnsupportedVersion(u16),
    /// Shorter than its header and lengths say.
    Truncated,
    /// Longer than its header and lengths say.
    TrailingBytes,
    /// The checksum does not match: the trace is damaged.
    BadChecksum,
    /// A header field is out of range (which one).
    BadHeader(&'static str),
    /// The body ended before the last tick (bit position).
    BodyTruncated,
    /// The body has bits left after the last tick.
    BodyTooLong,
    /// An escaped residual is not followed by its marker bit.
    BadCode,
    /// The replay's commands differ from the host's at this checkpoint (0-based).
    Diverged {
        /// Index of the first checkpoint that differs.
        checkpoint: u32,
    },
}

impl core::fmt::Display for TraceError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BadMagic => f.write_str("not a sixbar PIL trace (bad magic)"),
            Self::UnsupportedVersion(v) => {
                write!(f, "trace format version {v}, this build reads {VERSION}")
            }
            Self::Truncated => f.write_str("trace truncated"),
            Self::TrailingBytes => f.write_str("bytes after the end of the trace"),
            Self::BadChecksum => f.write_str("trace checksum mismatch (damaged)"),
            Self::BadHeader(w) => write!(f, "trace header: {w}"),
            Self::BodyTruncated => f.write_str("trace body ends before its last tick"),
            Self::BodyTooLong => f.write_str("trace body has data after its last tick"),
            Self::BadCode => f.write_str("trace body has an invalid residual code"),
            Self::Diverged { checkpoint } => {
                write!(
                    f,
                    "commands differ from the host's by checkpoint {checkpoint}"
                )
            }
        }
    }
}

/// The controller and gait a trace was recorded with: the options of `sixbar simulate --gait
/// rolling` that select them. [`controller_config`](Self::controller_config) and
/// [`rolling_config`](Self::rolling_config) build them as `sixbar simulate` does; the generator
/// checks that by reproducing the recorded commands on the host before it writes a trace.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scenario {
    /// `--heading` (degrees from world +x towards +y).
    pub heading_deg: f64,
    /// `--window` (us).
    pub window_us: u64,
    /// Not `--full-stroke`.
    pub early_retract: bool,
    /// `--overlap`.
    pub overlap: bool,
    /// The plant's control period (us).
    pub period_us: u64,
}

impl Scenario {
    /// The controller's limits for robot `p`: its stroke, the plant's period, the rest default.
    pub fn controller_config(&self, p: &RobotParams) -> ControllerConfig {
        ControllerConfig {
            min_length_m: p.bar_length_m as f32,
            max_length_m: p.bar_max_length_m as f32,
            control_period_us: self.period_us,
            ..ControllerConfig::default()
        }
    }

    /// The rolling gait's configuration for robot `p`.
    pub fn rolling_config(&self, p: &RobotParams) -> RollingConfig {
        RollingConfig {
            retracted_m: p.bar_length_m as f32,
            extended_m: p.bar_max_length_m as f32,
            window_us: self.window_us,
            early_retract: self.early_retract,
            overlap: self.overlap,
            overlap_rate_rad_s: 0.2,
            ..RollingConfig::default()
        }
    }

    /// The commanded heading; `None` if it is not finite.
    pub fn goal(&self) -> Option<Goal> {
        Goal::heading_deg(self.heading_deg)
    }
}

/// What the host computed from the trace's readings, for the target to match.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Expected {
    /// FNV-1a digest of every tick's command.
    pub digest: u64,
    /// The gait's counters after the last tick.
    pub stats: RollingStats,
}

/// One control tick of a trace: the controller time and the readings it was given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tick {
    /// Controller time of the tick (us).
    pub now_us: u64,
    /// What the sensors read.
    pub readings: BankReadings,
}

/// What a trace says about itself: everything but the checkpoints and the ticks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Header {
    /// Controller and gait.
    pub scenario: Scenario,
    /// Controller time of `Start` (us).
    pub start_us: u64,
    /// Ticks in the trace.
    pub ticks: u32,
    /// Ticks between checkpoints.
    pub checkpoint_every: u32,
    /// The host's results.
    pub expected: Expected,
}

/// A parsed trace, borrowing its bytes (e.g. `include_bytes!`).
#[derive(Clone, Copy, Debug)]
pub struct Trace<'a> {
    /// The header.
    pub header: Header,
    checkpoints: &'a [u8],
    body: &'a [u8],
}

fn take(b: &[u8], at: usize, n: usize) -> Result<&[u8], TraceError> {
    at.checked_add(n)
        .and_then(|end| b.get(at..end))
        .ok_or(TraceError::Truncated)
}

fn le_u16(b: &[u8], at: usize) -> Result<u16, TraceError> {
    let mut a = [0u8; 2];
    a.copy_from_slice(take(b, at, 2)?);
    Ok(u16::from_le_bytes(a))
}

fn le_u32(b: &[u8], at: usize) -> Result<u32, TraceError> {
    let mut a = [0u8; 4];
    a.copy_from_slice(take(b, at, 4)?);
    Ok(u32::from_le_bytes(a))
}

fn le_u64(b: &[u8], at: usize) -> Result<u64, TraceError> {
    let mut a = [0u8; 8];
    a.copy_from_slice(take(b, at, 8)?);
    Ok(u64::from_le_bytes(a))
}

fn fnv(bytes: &[u8]) -> u64 {
    let mut h = Fnv1a::new();
    h.write(bytes);
    h.finish()
}

impl<'a> Trace<'a> {
    /// Parses and checks a whole trace (header, lengths, checksum). The body is decoded by
    /// [`ticks`](Self::ticks).
    pub fn parse(bytes: &'a [u8]) -> Result<Self, TraceError> {
        if take(bytes, 0, 4)? != MAGIC {
            return Err(TraceError::BadMagic);
        }
        let version = le_u16(bytes, 4)?;
        if version != VERSION {
            return Err(TraceError::UnsupportedVersion(version));
        }
        let flags = le_u16(bytes, 6)?;
        if flags & !(FLAG_EARLY_RETRACT | FLAG_OVERLAP) != 0 {
            return Err(TraceError::BadHeader("unknown flags"));
        }
        let scenario = Scenario {
            heading_deg: f64::from_bits(le_u64(bytes, 8)?),
            window_us: le_u64(bytes, 16)?,
            early_retract: flags & FLAG_EARLY_RETRACT != 0,
            overlap: flags & FLAG_OVERLAP != 0,
            period_us: le_u64(bytes, 24)?,
        };
        if !scenario.heading_deg.is_finite() {
            return Err(TraceError::BadHeader("heading not finite"));
        }
        if scenario.window_us == 0 || scenario.period_us == 0 {
            return Err(TraceError::BadHeader("zero window or period"));
        }
        let start_us = le_u64(bytes, 32)?;
        let ticks = le_u32(bytes, 40)?;
        let checkpoint_every = le_u32(bytes, 44)?;
        if checkpoint_every == 0 {
            return Err(TraceError::BadHeader("zero checkpoint interval"));
        }
        let st = |k: usize| le_u32(bytes, 56 + 4 * k);
        let expected = Expected {
            digest: le_u64(bytes, 48)?,
            stats: RollingStats {
                actions: st(0)?,
                confirmed: st(1)?,
                unexpected: st(2)?,
                missed: st(3)?,
                early_retractions: st(4)?,
                overlaps: st(5)?,
            },
        };
        let body_len = le_u32(bytes, 80)? as usize;
        // lengths from the header: checked, a damaged one must not wrap around (32-bit usize)
        let checkpoints_len = ((ticks / checkpoint_every) as usize)
            .checked_mul(8)
            .ok_or(TraceError::Truncated)?;
        let checkpoints = take(bytes, HEADER_LEN, checkpoints_len)?;
        let body_at = HEADER_LEN + checkpoints.len();
        let body = take(bytes, body_at, body_len)?;
        let sum_at = body_at + body.len();
        let sum = le_u64(bytes, sum_at)?;
        if bytes.len() > sum_at + 8 {
            return Err(TraceError::TrailingBytes);
        }
        if fnv(take(bytes, 0, sum_at)?) != sum {
            return Err(TraceError::BadChecksum);
        }
        Ok(Self {
            header: Header {
                scenario,
                start_us,
                ticks,
                checkpoint_every,
                expected,
            },
            checkpoints,
            body,
        })
    }

    /// The host's running digest after `(i + 1) * checkpoint_every` ticks.
    pub fn checkpoint(&self, i: usize) -> Option<u64> {
        le_u64(self.checkpoints, 8 * i).ok()
    }

    /// Number of checkpoints.
    pub fn checkpoints(&self) -> usize {
        self.checkpoints.len() / 8
    }

    /// Body bytes (the encoded readings).
    pub fn body_len(&self) -> usize {
        self.body.len()
    }

    /// The ticks, decoded one by one. After an `Err` the iterator ends.
    pub fn ticks(&self) -> Ticks<'a> {
        let h = &self.header;
        Ticks {
            bits: BitReader::new(self.body),
            state: Channels::new(h.start_us, h.scenario.period_us),
            left: h.ticks,
            failed: false,
        }
    }
}

// --- shared channel state: predictions and adaptive Rice parameters ---------------------------

/// LOCO-I style running statistics of one channel's residual magnitudes.
#[derive(Clone, Copy, Debug)]
struct Rice {
    sum: u64,
    n: u32,
}

impl Rice {
    const fn new() -> Self {
        Self { sum: 4, n: 1 }
    }

    /// The smallest `k` with `n * 2^k >= sum` (at most 31).
    fn k(&self) -> u32 {
        let mut k = 0;
        while k < 31 && (u64::from(self.n) << k) < self.sum {
            k += 1;
        }
        k
    }

    fn update(&mut self, v: u32) {
        self.sum = self.sum.saturating_add(u64::from(v));
        self.n += 1;
        if self.n >= RICE_RESET {
            self.sum >>= 1;
            self.n >>= 1;
        }
    }
}

/// The last two bit patterns of an `f32` channel.
#[derive(Clone, Copy, Debug)]
struct Float {
    b1: u32,
    b2: u32,
    rice: Rice,
}

impl Float {
    const fn new() -> Self {
        Self {
            b1: 0,
            b2: 0,
            rice: Rice::new(),
        }
    }

    fn predict(&self) -> u32 {
        self.b1.wrapping_mul(2).wrapping_sub(self.b2)
    }

    fn push(&mut self, b: u32) {
        self.b2 = self.b1;
        self.b1 = b;
    }
}

/// Everything the encoder and the decoder track, identically.
#[derive(Clone, Copy, Debug)]
struct Channels {
    period_us: u64,
    now_us: u64,
    offset_us: i64,
    status: u64,
    contact: u16,
    floats: [Float; FLOATS],
}

#[cfg(not(target_os = "none"))]
fn zigzag(v: i64) -> u64 {
    ((v << 1) ^ (v >> 63)) as u64
}

fn unzigzag(u: u64) -> i64 {
    ((u >> 1) as i64) ^ -((u & 1) as i64)
}

#[cfg(not(target_os = "none"))]
fn zigzag32(v: i32) -> u32 {
    ((v << 1) ^ (v >> 31)) as u32
}

fn unzigzag32(u: u32) -> i32 {
    ((u >> 1) as i32) ^ -((u & 1) as i32)
}

#[cfg(not(target_os = "none"))]
fn floats_of(r: &BankReadings) -> [f32; FLOATS] {
    let mut f = [0.0f32; FLOATS];
    for (i, a) in r.actuators.iter().enumerate() {
        f[i] = a.length_m;
        f[BAR_COUNT + i] = a.force_n;
    }
    f[12..16].copy_from_slice(&r.imu.orientation_wxyz);
    f[16..19].copy_from_slice(&r.imu.angular_rate_rad_s);
    f[19..22].copy_from_slice(&r.imu.specific_force_m_s2);
    f
}

fn set_floats(r: &mut BankReadings, f: &[f32; FLOATS]) {
    for (i, a) in r.actuators.iter_mut().enumerate() {
        a.length_m = f[i];
        a.force_n = f[BAR_COUNT + i];
    }
    r.imu.orientation_wxyz.copy_from_slice(&f[12..16]);
    r.imu.angular_rate_rad_s.copy_from_slice(&f[16..19]);
    r.imu.specific_force_m_s2.copy_from_slice(&f[19..22]);
}

#[cfg(not(target_os = "none"))]
fn status_of(r: &BankReadings) -> u64 {
    r.actuators
        .iter()
        .enumerate()
        .fold(0u64, |s, (i, a)| s | (u64::from(a.status.0) << (8 * i)))
}

impl Channels {
    fn new(start_us: u64, period_us: u64) -> Self {
        Self {
            period_us,
            now_us: start_us.wrapping_sub(period_us),
            offset_us: 0,
            status: 0,
            contact: 0,
            floats: [Float::new(); FLOATS],
        }
    }

    fn predicted_now(&self) -> u64 {
        self.now_us.wrapping_add(self.period_us)
    }
}

// --- decoding ---------------------------------------------------------------------------------

/// Reads bits, least significant first, refusing to read past the end.
#[derive(Clone, Copy, Debug)]
struct BitReader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> BitReader<'a> {
    const fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, pos: 0 }
    }

    fn bit(&mut self) -> Result<bool, TraceError> {
        let byte = self
            .bytes
            .get(self.pos / 8)
            .ok_or(TraceError::BodyTruncated)?;
        let b = (byte >> (self.pos % 8)) & 1 != 0;
        self.pos += 1;
        Ok(b)
    }

    /// `n <= 64` bits as an integer, first bit least significant.
    fn bits(&mut self, n: u32) -> Result<u64, TraceError> {
        let mut v = 0u64;
        for i in 0..n.min(64) {
            if self.bit()? {
                v |= 1 << i;
            }
        }
        Ok(v)
    }

    fn rice(&mut self, k: u32) -> Result<u32, TraceError> {
        let mut q = 0u32;
        while !self.bit()? {
            q += 1;
            if q == ESCAPE_Q {
                // the terminating one, then the raw value
                if !self.bit()? {
                    return Err(TraceError::BadCode);
                }
                return Ok(self.bits(32)? as u32);
            }
        }
        let low = self.bits(k)? as u32;
        Ok(q.wrapping_shl(k) | low)
    }

    /// The rest of the body is padding: fewer than 8 zero bits.
    fn at_end(&self) -> bool {
        let used = self.pos.div_ceil(8);
        used == self.bytes.len()
            && self.bytes.last().is_none_or(|&b| {
                let r = self.pos % 8;
                r == 0 || b >> r == 0
            })
    }
}

/// Iterator over the ticks of a [`Trace`].
#[derive(Clone, Debug)]
pub struct Ticks<'a> {
    bits: BitReader<'a>,
    state: Channels,
    left: u32,
    failed: bool,
}

impl Ticks<'_> {
    fn decode(&mut self) -> Result<Tick, TraceError> {
        let s = &mut self.state;
        let rd = &mut self.bits;
        let mut now = s.predicted_now();
        if rd.bit()? {
            if rd.bit()? {
                now = now.wrapping_add(unzigzag(rd.bits(64)?) as u64);
            }
            if rd.bit()? {
                s.offset_us = s.offset_us.wrapping_add(unzigzag(rd.bits(64)?));
            }
            if rd.bit()? {
                s.status ^= rd.bits(48)?;
            }
            if rd.bit()? {
                s.contact ^= rd.bits(16)? as u16;
            }
        }
        s.now_us = now;
        let mut f = [0.0f32; FLOATS];
        for (c, out) in s.floats.iter_mut().zip(f.iter_mut()) {
            let z = rd.rice(c.rice.k())?;
            c.rice.update(z);
            let b = c.predict().wrapping_add(unzigzag32(z) as u32);
            c.push(b);
            *out = f32::from_bits(b);
        }
        let mut r = BankReadings {
            time_us: now.wrapping_add(s.offset_us as u64),
            ground_contact: s.contact,
            ..BankReadings::default()
        };
        set_floats(&mut r, &f);
        for (i, a) in r.actuators.iter_mut().enumerate() {
            a.status = Status((s.status >> (8 * i)) as u8);
        }
        Ok(Tick {
            now_us: now,
            readings: r,
        })
    }
}

impl Iterator for Ticks<'_> {
    type Item = Result<Tick, TraceError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        if self.left == 0 {
            if !self.bits.at_end() {
                self.failed = true;
                return Some(Err(TraceError::BodyTooLong));
            }
            return None;
        }
        self.left -= 1;
        let t = self.decode();
        self.failed = t.is_err();
        Some(t)
    }
}

// --- the replay -------------------------------------------------------------------------------

/// What a replay computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Replayed {
    /// Ticks replayed.
    pub ticks: u64,
    /// Digest of every command.
    pub digest: CommandDigest,
}

/// Feeds every tick of `trace` to `tick` (which runs the controller: `ctrl.tick(now, Ok(r))`
/// and returns its command), digests the commands and compares the running digest with the
/// host's at every checkpoint. The caller hands `Start` to its controller at
/// [`Header::start_us`] first. `Err` at the first checkpoint that differs (or a damaged body).
pub fn replay(
    trace: &Trace<'_>,
    mut tick: impl FnMut(u64, &BankReadings) -> BankCommand,
) -> Result<Replayed, TraceError> {
    let mut digest = CommandDigest::new();
    let every = u64::from(trace.header.checkpoint_every);
    for t in trace.ticks() {
        let t = t?;
        let cmd = tick(t.now_us, &t.readings);
        digest.push(&cmd);
        let n = digest.count();
        if every != 0 && n.is_multiple_of(every) {
            let i = n / every - 1;
            if trace.checkpoint(i as usize) != Some(digest.digest()) {
                return Err(TraceError::Diverged {
                    checkpoint: i as u32,
                });
            }
        }
    }
    Ok(Replayed {
        ticks: digest.count(),
        digest,
    })
}

/// One completed action of the rolling gait as one line, printed the same way by the host
/// generator and the firmware so that the check can compare the two lists: gait time of the
/// confirmation, bars, start face, sensed face, predicted face (face indices of the tip table),
/// verdict.
pub struct EventLine<'a>(pub &'a RollEvent);

impl core::fmt::Display for EventLine<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let e = self.0;
        write!(f, "#{} t={} us bars=", e.index, e.confirmed_us)?;
        let mut first = true;
        for b in 0..BAR_COUNT {
            if e.bars & (1 << b) != 0 {
                write!(f, "{}L{}", if first { "" } else { "+" }, b + 1)?;
                first = false;
            }
        }
        write!(
            f,
            " face {} -> {} (predicted {}) {:?}",
            e.start, e.sensed, e.expected, e.result
        )
    }
}

// --- encoding (host only) ---------------------------------------------------------------------

/// Writes bits, least significant first.
#[cfg(not(target_os = "none"))]
struct BitWriter<'o, O: Extend<u8>> {
    out: &'o mut O,
    acc: u64,
    n: u32,
    bytes: usize,
}

#[cfg(not(target_os = "none"))]
impl<'o, O: Extend<u8>> BitWriter<'o, O> {
    fn new(out: &'o mut O) -> Self {
        Self {
            out,
            acc: 0,
            n: 0,
            bytes: 0,
        }
    }

    fn bits(&mut self, v: u64, n: u32) {
        for i in 0..n.min(64) {
            self.bit((v >> i) & 1 != 0);
        }
    }

    fn bit(&mut self, b: bool) {
        self.acc |= u64::from(b) << self.n;
        self.n += 1;
        if self.n == 8 {
            self.out.extend([self.acc as u8]);
            self.bytes += 1;
            self.acc = 0;
            self.n = 0;
        }
    }

    fn rice(&mut self, v: u32, k: u32) {
        let q = v >> k;
        if q >= ESCAPE_Q {
            for _ in 0..ESCAPE_Q {
                self.bit(false);
            }
            self.bit(true);
            self.bits(u64::from(v), 32);
        } else {
            for _ in 0..q {
                self.bit(false);
            }
            self.bit(true);
            self.bits(u64::from(v), k);
        }
    }

    /// Pads to a whole byte; returns the bytes written.
    fn finish(mut self) -> usize {
        while self.n != 0 {
            self.bit(false);
        }
        self.bytes
    }
}

/// Encodes ticks into a trace body (host side).
#[cfg(not(target_os = "none"))]
pub struct Encoder {
    state: Channels,
    ticks: u32,
}

#[cfg(not(target_os = "none"))]
impl Encoder {
    /// A body whose first tick is expected at `start_us`, one every `period_us`.
    pub fn new(start_us: u64, period_us: u64) -> Self {
        Self {
            state: Channels::new(start_us, period_us),
            ticks: 0,
        }
    }

    /// Ticks encoded so far.
    pub fn ticks(&self) -> u32 {
        self.ticks
    }

    /// Appends the body of `ticks` to `out`; returns its length in bytes.
    pub fn encode<O: Extend<u8>>(
        &mut self,
        ticks: impl IntoIterator<Item = Tick>,
        out: &mut O,
    ) -> usize {
        let mut w = BitWriter::new(out);
        for t in ticks {
            let s = &mut self.state;
            let r = &t.readings;
            let dt = t.now_us.wrapping_sub(s.predicted_now()) as i64;
            let offset = r.time_us.wrapping_sub(t.now_us) as i64;
            let d_off = offset.wrapping_sub(s.offset_us);
            let status = status_of(r);
            let (d_status, d_contact) = (status ^ s.status, r.ground_contact ^ s.contact);
            let rare = [dt != 0, d_off != 0, d_status != 0, d_contact != 0];
            w.bit(rare.iter().any(|&x| x));
            if rare.iter().any(|&x| x) {
                for (changed, value, n) in [
                    (rare[0], zigzag(dt), 64),
                    (rare[1], zigzag(d_off), 64),
                    (rare[2], d_status, 48),
                    (rare[3], u64::from(d_contact), 16),
                ] {
                    w.bit(changed);
                    if changed {
                        w.bits(value, n);
                    }
                }
            }
            s.now_us = t.now_us;
            s.offset_us = offset;
            s.status = status;
            s.contact = r.ground_contact;
            for (c, v) in s.floats.iter_mut().zip(floats_of(r)) {
                let b = v.to_bits();
                let z = zigzag32(b.wrapping_sub(c.predict()) as i32);
                w.rice(z, c.rice.k());
                c.rice.update(z);
                c.push(b);
            }
            self.ticks += 1;
        }
        w.finish()
    }
}

/// Assembles a whole trace (host side): header, checkpoints, `body`, checksum. `checkpoints`
/// are the running digests after every `checkpoint_every` ticks (`ticks / checkpoint_every` of
/// them).
#[cfg(not(target_os = "none"))]
pub fn assemble<O: Extend<u8>>(header: &Header, checkpoints: &[u64], body: &[u8], out: &mut O) {
    let Header {
        scenario,
        start_us,
        ticks,
        checkpoint_every,
        expected,
    } = header;
    let mut h = Fnv1a::new();
    let mut put = |b: &[u8]| {
        h.write(b);
        out.extend(b.iter().copied());
    };
    let flags = if scenario.early_retract {
        FLAG_EARLY_RETRACT
    } else {
        0
    } | if scenario.overlap { FLAG_OVERLAP } else { 0 };
    put(&MAGIC);
    put(&VERSION.to_le_bytes());
    put(&flags.to_le_bytes());
    put(&scenario.heading_deg.to_bits().to_le_bytes());
    put(&scenario.window_us.to_le_bytes());
    put(&scenario.period_us.to_le_bytes());
    put(&start_us.to_le_bytes());
    put(&ticks.to_le_bytes());
    put(&checkpoint_every.to_le_bytes());
    put(&expected.digest.to_le_bytes());
    let s = &expected.stats;
    for v in [
        s.actions,
        s.confirmed,
        s.unexpected,
        s.missed,
        s.early_retractions,
        s.overlaps,
    ] {
        put(&v.to_le_bytes());
    }
    put(&(body.len() as u32).to_le_bytes());
    for c in checkpoints {
        put(&c.to_le_bytes());
    }
    put(body);
    let sum = h.finish();
    out.extend(sum.to_le_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;
    extern crate std;
    use std::vec::Vec;

    /// xorshift64*, deterministic test data.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
        }
    }

    fn scenario() -> Scenario {
        Scenario {
            heading_deg: 45.0,
            window_us: 2_400_000,
            early_retract: true,
            overlap: true,
            period_us: 1000,
        }
    }

    /// Smooth signals with the awkward cases mixed in: NaN payloads, infinities, -0.0,
    /// subnormals, sign changes, a clock jump, status and contact changes.
    fn ticks(n: usize, start_us: u64) -> Vec<Tick> {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let mut out = Vec::new();
        let mut now = start_us;
        for k in 0..n {
            let x = k as f32 * 1e-3;
            let mut r = BankReadings {
                time_us: now + if k > n / 2 { 7 } else { 0 },
                ground_contact: if k % 97 < 40 { 0x0C10 } else { 0x0830 },
                ..Default::default()
            };
            for (i, a) in r.actuators.iter_mut().enumerate() {
                a.length_m = 0.18 + 0.04 * (x + i as f32).sin();
                a.force_n = 3.0 * (7.0 * x).cos() + (rng.next() % 1000) as f32 * 1e-4;
                a.status = Status(if k > 300 && i == 2 {
                    Status::HOMED | Status::BRAKED
                } else {
                    Status::HOMED
                });
            }
            r.imu.orientation_wxyz = [x.cos(), x.sin(), -0.0, 1e-40];
            r.imu.angular_rate_rad_s = [
                (3.0 * x).sin() * 1e-3,
                f32::from_bits(rng.next() as u32),
                if k % 50 == 0 { f32::NAN } else { 0.5 },
            ];
            r.imu.specific_force_m_s2 = [0.0, f32::INFINITY, 9.81 - x];
            out.push(Tick {
                now_us: now,
                readings: r,
            });
            now += if k == n / 3 { 1750 } else { 1000 };
        }
        out
    }

    fn build(t: &[Tick], start_us: u64, every: u32) -> Vec<u8> {
        let mut enc = Encoder::new(start_us, 1000);
        let mut body = Vec::new();
        let len = enc.encode(t.iter().copied(), &mut body);
        assert_eq!(len, body.len());
        let mut d = CommandDigest::new();
        let mut cps = Vec::new();
        for (k, tick) in t.iter().enumerate() {
            d.push(&command_of(&tick.readings));
            if (k as u32 + 1).is_multiple_of(every) {
                cps.push(d.digest());
            }
        }
        let expected = Expected {
            digest: d.digest(),
            stats: RollingStats {
                actions: 4,
                confirmed: 3,
                ..Default::default()
            },
        };
        let mut out = Vec::new();
        let header = Header {
            scenario: scenario(),
            start_us,
            ticks: t.len() as u32,
            checkpoint_every: every,
            expected,
        };
        assemble(&header, &cps, &body, &mut out);
        out
    }

    /// A stand-in controller: the command is the measured lengths.
    fn command_of(r: &BankReadings) -> BankCommand {
        BankCommand {
            target_length_m: r.actuators.map(|a| a.length_m),
        }
    }

    fn same_bits(a: &BankReadings, b: &BankReadings) -> bool {
        let f = |r: &BankReadings| floats_of(r).map(f32::to_bits);
        a.time_us == b.time_us
            && a.ground_contact == b.ground_contact
            && status_of(a) == status_of(b)
            && f(a) == f(b)
    }

    #[test]
    fn every_bit_of_every_reading_round_trips() {
        let t = ticks(1000, 5_000_123);
        let bytes = build(&t, 5_000_123, 100);
        let tr = Trace::parse(&bytes).unwrap();
        assert_eq!(tr.header.scenario, scenario());
        assert_eq!(
            (tr.header.start_us, tr.header.ticks, tr.checkpoints()),
            (5_000_123, 1000, 10)
        );
        assert_eq!(tr.header.expected.stats.confirmed, 3);
        let back: Vec<Tick> = tr.ticks().map(Result::unwrap).collect();
        assert_eq!(back.len(), t.len());
        for (a, b) in t.iter().zip(&back) {
            assert_eq!(a.now_us, b.now_us);
            assert!(same_bits(&a.readings, &b.readings), "{a:?}\n{b:?}");
        }
        // smooth channels cost a few bits, not the 94 raw bytes of a tick
        assert!(tr.body_len() < 1000 * 60, "{}", tr.body_len());
    }

    #[test]
    fn replay_matches_the_checkpoints_and_reports_the_first_divergence() {
        let t = ticks(1000, 0);
        let bytes = build(&t, 0, 100);
        let tr = Trace::parse(&bytes).unwrap();
        let ok = replay(&tr, |_, r| command_of(r)).unwrap();
        assert_eq!(ok.ticks, 1000);
        assert_eq!(ok.digest.digest(), tr.header.expected.digest);
        // one ulp in one command after tick 450: checkpoint 4 (ticks 401..500) differs
        let mut k = 0;
        let bad = replay(&tr, |_, r| {
            k += 1;
            let mut c = command_of(r);
            if k == 451 {
                c.target_length_m[3] = f32::from_bits(c.target_length_m[3].to_bits() ^ 1);
            }
            c
        });
        assert_eq!(bad, Err(TraceError::Diverged { checkpoint: 4 }));
    }

    #[test]
    fn damage_is_an_error_never_a_panic() {
        let t = ticks(200, 1000);
        let bytes = build(&t, 1000, 64);
        assert!(Trace::parse(&bytes).is_ok());
        // every truncation
        for n in 0..bytes.len() {
            assert!(Trace::parse(&bytes[..n]).is_err(), "{n}");
        }
        let mut long = bytes.clone();
        long.push(0);
        assert_eq!(Trace::parse(&long).err(), Some(TraceError::TrailingBytes));
        // every single-bit flip is caught by the checksum (or the header checks)
        for i in 0..bytes.len() {
            let mut b = bytes.clone();
            b[i] ^= 1 << (i % 8);
            assert!(Trace::parse(&b).is_err(), "byte {i}");
        }
        let mut v = bytes.clone();
        v[4] = 9;
        assert_eq!(
            Trace::parse(&v).err(),
            Some(TraceError::UnsupportedVersion(9))
        );
        assert_eq!(Trace::parse(b"SXPQ").err(), Some(TraceError::BadMagic));
    }

    /// Bodies of random bytes with a valid checksum: decoding ends in an error or in ticks,
    /// never in a panic or a loop.
    #[test]
    fn random_bodies_decode_or_fail_cleanly() {
        let mut rng = Rng(7);
        for round in 0..200 {
            let len = (rng.next() % 300) as usize;
            let body: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
            let ticks = (rng.next() % 40) as u32;
            let mut out = Vec::new();
            let expected = Expected {
                digest: 0,
                stats: RollingStats::default(),
            };
            let every = 1 + (round % 7);
            let cps: Vec<u64> = (0..ticks / every).map(|_| rng.next()).collect();
            let header = Header {
                scenario: scenario(),
                start_us: 0,
                ticks,
                checkpoint_every: every,
                expected,
            };
            assemble(&header, &cps, &body, &mut out);
            let tr = Trace::parse(&out).unwrap();
            let n = tr.ticks().take(1000).count();
            assert!(n <= ticks as usize + 1);
            let _ = replay(&tr, |_, r| command_of(r));
        }
    }

    #[test]
    fn bad_headers_are_refused() {
        let t = ticks(10, 0);
        let good = build(&t, 0, 5);
        let reseal = |mut b: Vec<u8>| {
            let n = b.len() - 8;
            let s = fnv(&b[..n]);
            b[n..].copy_from_slice(&s.to_le_bytes());
            b
        };
        let mut b = good.clone();
        b[44..48].copy_from_slice(&0u32.to_le_bytes());
        assert_eq!(
            Trace::parse(&reseal(b)).err(),
            Some(TraceError::BadHeader("zero checkpoint interval"))
        );
        let mut b = good.clone();
        b[8..16].copy_from_slice(&f64::NAN.to_bits().to_le_bytes());
        assert_eq!(
            Trace::parse(&reseal(b)).err(),
            Some(TraceError::BadHeader("heading not finite"))
        );
        let mut b = good.clone();
        b[6] = 0x80;
        assert_eq!(
            Trace::parse(&reseal(b)).err(),
            Some(TraceError::BadHeader("unknown flags"))
        );
        // a body one byte longer than its ticks need
        let tr = Trace::parse(&good).unwrap();
        let mut body = tr.body.to_vec();
        body.push(0);
        let mut out = Vec::new();
        let cps: Vec<u64> = (0..2).map(|i| tr.checkpoint(i).unwrap()).collect();
        let header = Header {
            ticks: 10,
            checkpoint_every: 5,
            ..tr.header
        };
        assemble(&header, &cps, &body, &mut out);
        let tr = Trace::parse(&out).unwrap();
        assert_eq!(tr.ticks().last(), Some(Err(TraceError::BodyTooLong)));
    }

    #[test]
    fn scenario_builds_the_cli_configuration() {
        let p = RobotParams::default();
        let s = scenario();
        let c = s.controller_config(&p);
        assert_eq!((c.min_length_m, c.max_length_m), (0.18, 0.26));
        assert_eq!(c.control_period_us, 1000);
        let g = s.rolling_config(&p);
        assert_eq!(
            (g.window_us, g.early_retract, g.overlap),
            (2_400_000, true, true)
        );
        assert!(s.goal().is_some());
        let bad = Scenario {
            heading_deg: f64::INFINITY,
            ..s
        };
        assert!(bad.goal().is_none());
    }
}
