//! The log format and the recorder, end to end through real files.

use serde::{Deserialize, Serialize};
use sixbar_record::{
    Entry, FrameFault, Header, LogReader, LogWriter, OnDamage, Recorder, RecorderConfig, read_log,
};
use std::io::{self, Write};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// A record with the shapes the real frames have: integers, float arrays, an enum.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
enum Rec {
    Command {
        tick: u64,
        lengths_m: [f32; 6],
    },
    Sensor {
        time_us: u64,
        forces_n: [f32; 6],
        contact: u16,
    },
    Note(String),
}

fn rec(i: u64) -> Rec {
    let x = i as f32 * 1e-3;
    match i % 3 {
        0 => Rec::Command {
            tick: i,
            lengths_m: [0.18 + x, -x, f32::MIN_POSITIVE, 0.0, -0.0, 1e30],
        },
        1 => Rec::Sensor {
            time_us: i * 1000,
            forces_n: [x; 6],
            contact: (i as u16) << 3,
        },
        _ => Rec::Note(format!("tick {i}\0with a zero byte")),
    }
}

fn header() -> Header {
    Header {
        tool: "sixbar-record tests".into(),
        source: "test".into(),
        gait_table: "L1 + - 0\nL2 0 + -".into(),
        string_law: "bidirectional".into(),
        dt_s: 1e-4,
        control_period_us: 1000,
        rest_face: Some([4, 10, 11]),
        ..Header::default()
    }
}

fn write_log(path: &std::path::Path, n: u64) -> Vec<u64> {
    // Returns the byte offset at which each entry frame starts (plus the final end offset).
    let mut w = LogWriter::new(std::fs::File::create(path).unwrap(), &header()).unwrap();
    let mut offsets = vec![w.bytes()];
    for i in 0..n {
        w.record(&rec(i)).unwrap();
        offsets.push(w.bytes());
    }
    w.finish().unwrap();
    offsets
}

#[test]
fn round_trip_through_the_recorder_thread() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.log");
    let mut r = Recorder::start(&path, &header()).unwrap();
    for i in 0..10_000 {
        assert!(r.record(rec(i)));
    }
    let stats = r.finish().unwrap();
    assert_eq!(
        (stats.offered, stats.written, stats.lost),
        (10_000, 10_000, 0)
    );
    assert_eq!(stats.bytes, std::fs::metadata(&path).unwrap().len());

    let log = read_log::<Rec>(&path, OnDamage::Stop).unwrap();
    assert_eq!(log.header, header());
    assert!(log.is_complete(), "{:?}", log.problems());
    assert_eq!(log.problems(), None);
    assert_eq!(log.end.unwrap().records, 10_000);
    assert_eq!(log.records, (0..10_000).map(rec).collect::<Vec<_>>());
    // Float bit patterns survive exactly (the replay check depends on it).
    let Rec::Command { lengths_m, .. } = &log.records[0] else {
        panic!()
    };
    assert_eq!(lengths_m[4].to_bits(), (-0.0f32).to_bits());
}

#[test]
fn dropping_the_recorder_still_closes_the_log() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dropped.log");
    {
        let mut r = Recorder::start(&path, &header()).unwrap();
        for i in 0..50 {
            r.record(rec(i));
        }
    }
    let log = read_log::<Rec>(&path, OnDamage::Stop).unwrap();
    assert!(log.is_complete());
    assert_eq!(log.records.len(), 50);
}

#[test]
fn a_truncated_tail_loses_only_the_last_frame() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("full.log");
    let offsets = write_log(&path, 40);
    let bytes = std::fs::read(&path).unwrap();
    let cut_path = dir.path().join("cut.log");
    // Cut at every byte inside the entry frames: all frames that end before the cut survive.
    for cut in offsets[0] as usize..bytes.len() {
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        let log = read_log::<Rec>(&cut_path, OnDamage::Stop).unwrap();
        let complete = offsets.iter().filter(|&&o| o as usize <= cut).count() - 1;
        assert_eq!(log.records.len(), complete.min(40), "cut at {cut}");
        assert_eq!(
            log.records,
            (0..complete.min(40) as u64).map(rec).collect::<Vec<_>>()
        );
        assert!(log.end.is_none());
        let at_boundary = offsets.contains(&(cut as u64));
        if at_boundary {
            assert!(
                log.damage.is_empty(),
                "cut at a frame boundary is a clean (unfinished) log"
            );
            assert!(log.problems().unwrap().contains("no end frame"));
        } else {
            assert_eq!(log.damage.len(), 1, "cut at {cut}");
            let d = &log.damage[0];
            assert!(matches!(d.fault, FrameFault::Truncated { .. }), "{d}");
            assert_eq!(d.offset, offsets[complete]);
            assert_eq!(d.records_before, complete as u64);
            assert_eq!(d.frame, complete as u64 + 1);
        }
    }
}

#[test]
fn a_corrupted_middle_frame_is_located_and_can_be_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.log");
    let offsets = write_log(&path, 30);
    let mut bytes = std::fs::read(&path).unwrap();
    let victim = 12; // entry frame carrying record 12
    let start = offsets[victim] as usize;
    bytes[start + 3] ^= 0x40;
    std::fs::write(&path, &bytes).unwrap();

    let stopped = read_log::<Rec>(&path, OnDamage::Stop).unwrap();
    assert_eq!(stopped.records, (0..12).map(rec).collect::<Vec<_>>());
    assert_eq!(stopped.damage.len(), 1);
    let d = &stopped.damage[0];
    assert_eq!(
        (d.frame, d.offset, d.records_before),
        (13, start as u64, 12)
    );
    let msg = d.to_string();
    assert!(
        msg.contains(&format!("byte offset {start}")) && msg.contains("frame 13"),
        "{msg}"
    );
    // the end frame is there, it was just not read: not "no end frame"
    let problems = stopped.problems().unwrap();
    assert!(problems.contains("reading stopped there"), "{problems}");
    assert!(!problems.contains("no end frame"), "{problems}");

    let skipped = read_log::<Rec>(&path, OnDamage::Skip).unwrap();
    let expected: Vec<Rec> = (0..30).filter(|&i| i != 12).map(rec).collect();
    assert_eq!(skipped.records, expected);
    assert_eq!(skipped.damage.len(), 1);
    assert_eq!(skipped.gaps.len(), 1);
    assert_eq!(
        (skipped.gaps[0].before_record, skipped.gaps[0].count),
        (12, None)
    );
    assert!(skipped.end.is_some());
    assert!(!skipped.is_complete());
    assert!(!skipped.problems().unwrap().contains("reading stopped"));
}

#[test]
fn a_log_damaged_everywhere_is_summed_up_in_a_few_places() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.log");
    let offsets = write_log(&path, 30);
    let mut bytes = std::fs::read(&path).unwrap();
    for &o in &offsets[..20] {
        bytes[o as usize + 3] ^= 0x40;
    }
    std::fs::write(&path, &bytes).unwrap();
    let log = read_log::<Rec>(&path, OnDamage::Skip).unwrap();
    assert_eq!(log.damage.len(), 20);
    let problems = log.problems().unwrap();
    assert_eq!(problems.matches("at byte offset").count(), 5, "{problems}");
    assert!(
        problems.contains("and 15 more damaged frames"),
        "{problems}"
    );
}

#[test]
fn a_zero_byte_injected_mid_frame_splits_it_but_the_next_frames_survive() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.log");
    let offsets = write_log(&path, 10);
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[offsets[4] as usize + 2] = 0;
    std::fs::write(&path, &bytes).unwrap();
    let log = read_log::<Rec>(&path, OnDamage::Skip).unwrap();
    let expected: Vec<Rec> = (0..10).filter(|&i| i != 4).map(rec).collect();
    assert_eq!(log.records, expected);
    assert!(!log.damage.is_empty() && log.damage.len() <= 2);
    assert!(log.end.is_some());
}

#[test]
fn bad_files_are_refused_with_a_reason() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.log");
    std::fs::write(&p, b"t,com_x\n0,0\n").unwrap();
    let e = read_log::<Rec>(&p, OnDamage::Stop).unwrap_err();
    assert!(e.to_string().contains("not a sixbar log"), "{e}");

    write_log(&p, 3);
    let mut bytes = std::fs::read(&p).unwrap();
    bytes[15] ^= 0xFF; // inside the header frame
    std::fs::write(&p, &bytes).unwrap();
    let e = read_log::<Rec>(&p, OnDamage::Stop).unwrap_err();
    assert!(e.to_string().contains("header"), "{e}");

    let e = read_log::<Rec>(dir.path().join("missing.log"), OnDamage::Stop).unwrap_err();
    assert!(e.to_string().contains("No such file"), "{e}");

    let e = Recorder::<Rec>::start(dir.path().join("no/such/dir/run.log"), &header())
        .err()
        .unwrap();
    assert!(e.to_string().contains("cannot create log"), "{e}");

    // a header with a valid checksum but values no reader can compute with
    let mut bad_robot = header();
    bad_robot.robot.bar_length_m = 0.0;
    let mut bad_law = header();
    bad_law.string_law = "weird".into();
    let mut bad_face = header();
    bad_face.rest_face = Some([99, 100, 101]);
    for (h, why) in [
        (bad_robot, "the header's robot is invalid"),
        (bad_law, "unknown string law"),
        (bad_face, "rest face"),
    ] {
        LogWriter::new(std::fs::File::create(&p).unwrap(), &h)
            .unwrap()
            .finish()
            .unwrap();
        let e = read_log::<Rec>(&p, OnDamage::Stop).unwrap_err();
        assert!(e.to_string().contains(why), "{why}: {e}");
    }
}

#[test]
fn a_log_of_another_record_type_fails_to_decode_per_frame() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("run.log");
    write_log(&p, 5);
    let mut reader = LogReader::<_, [u64; 4]>::open(&p).unwrap();
    let first = reader.next().unwrap().unwrap_err();
    assert!(matches!(first.fault, FrameFault::Decode(_)), "{first}");
}

/// A sink whose writes block until the test opens the gate, and which says when a write is
/// waiting: a disk that stalls on command.
#[derive(Clone)]
struct StallingSink {
    state: Arc<(Mutex<SinkState>, Condvar)>,
}

#[derive(Default)]
struct SinkState {
    open: bool,
    waiting: bool,
    bytes: Vec<u8>,
}

impl StallingSink {
    fn new() -> Self {
        Self {
            state: Arc::new((Mutex::new(SinkState::default()), Condvar::new())),
        }
    }
    fn wait_until_stalled(&self) {
        let (m, cv) = &*self.state;
        let g = cv
            .wait_timeout_while(m.lock().unwrap(), Duration::from_secs(10), |s| !s.waiting)
            .unwrap();
        assert!(g.0.waiting, "the writer thread never blocked on the sink");
    }
    fn open(&self) {
        let (m, cv) = &*self.state;
        m.lock().unwrap().open = true;
        cv.notify_all();
    }
    fn bytes(&self) -> Vec<u8> {
        self.state.0.lock().unwrap().bytes.clone()
    }
}

impl Write for StallingSink {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let (m, cv) = &*self.state;
        let mut g = m.lock().unwrap();
        g.waiting = true;
        cv.notify_all();
        while !g.open {
            g = cv.wait(g).unwrap();
        }
        g.bytes.extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

#[test]
fn a_full_channel_is_counted_marked_and_never_blocks_the_producer() {
    let sink = StallingSink::new();
    let capacity = 8;
    let config = RecorderConfig {
        capacity,
        buffer_bytes: 1 << 16,
    };
    let mut r = Recorder::to_writer(sink.clone(), &header(), config).unwrap();
    // The writer thread finds the channel empty, flushes the header and stalls in the sink.
    sink.wait_until_stalled();

    let t0 = Instant::now();
    let accepted: Vec<bool> = (0..capacity as u64 + 5).map(|i| r.record(rec(i))).collect();
    assert!(
        t0.elapsed() < Duration::from_millis(500),
        "record() blocked"
    );
    assert_eq!(accepted.iter().filter(|&&a| a).count(), capacity);
    assert!(accepted[capacity..].iter().all(|&a| !a));
    assert_eq!(r.lost(), 5);

    sink.open();
    let deadline = Instant::now() + Duration::from_secs(10);
    while r.queued() > 0 {
        assert!(Instant::now() < deadline, "writer did not drain");
        std::thread::sleep(Duration::from_millis(1));
    }
    for i in 100..103 {
        assert!(r.record(rec(i)));
    }
    let stats = r.finish().unwrap();
    assert_eq!(
        (stats.offered, stats.written, stats.lost),
        (capacity as u64 + 8, capacity as u64 + 3, 5)
    );
    assert_eq!(stats.peak_queue, capacity);

    // The gap sits exactly where the records went missing.
    let reader = LogReader::<_, Rec>::new(io::Cursor::new(sink.bytes())).unwrap();
    let entries: Vec<Entry<Rec>> = reader.map(Result::unwrap).collect();
    let mut expected: Vec<Entry<Rec>> = (0..capacity as u64)
        .map(|i| Entry::Record(rec(i)))
        .collect();
    expected.push(Entry::Lost { count: 5 });
    expected.extend((100..103).map(|i| Entry::Record(rec(i))));
    expected.push(Entry::End(sixbar_record::Summary {
        records: capacity as u64 + 3,
        lost: 5,
    }));
    assert_eq!(entries, expected);

    let log = sixbar_record::read_log_from(
        LogReader::<_, Rec>::new(io::Cursor::new(sink.bytes())).unwrap(),
        OnDamage::Stop,
    )
    .unwrap();
    assert_eq!(log.lost_records(), 5);
    assert_eq!(log.gaps[0].before_record, capacity);
    assert!(log.problems().unwrap().contains("5 records were lost"));
}
