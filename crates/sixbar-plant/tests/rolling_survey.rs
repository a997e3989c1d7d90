//! Survey (ignored by default): from every resting face, extend each bar and each pair of bars
//! with a 5 s STEP, hold, retract, and print where the robot ends up.

use sixbar_hal::BankCommand;
use sixbar_model::Robot;
use sixbar_model::hull::Hull;
use sixbar_plant::world::step;
use sixbar_plant::{Plant, PlantConfig, StringLaw};

fn face_of(bits: u16) -> String {
    (0..12)
        .filter(|i| bits & (1 << i) != 0)
        .map(|i| format!("{}", i + 1))
        .collect::<Vec<_>>()
        .join(",")
}

fn run(law: StringLaw, face: [usize; 3], bars: &[usize], base: f32) -> String {
    let cfg = PlantConfig {
        string_law: law,
        rest_face: Some(face),
        ..Default::default()
    };
    let mut p = Plant::new(Robot::paper(), cfg).unwrap();
    p.settle();
    let lo = 0.18f64;
    let mut out = String::new();
    // ramp to base
    let mut t = 0.0;
    let mut cmd = |t: f64, lens: &dyn Fn(f64) -> [f64; 6], p: &mut Plant| {
        let l = lens(t);
        p.apply_command(&BankCommand {
            target_length_m: l.map(|x| x as f32),
        })
        .unwrap();
        p.advance(1000);
    };
    let b = base as f64;
    let ramp = |t: f64| [step(t, 0.0, lo, 3.0, b); 6];
    while t < 4.0 {
        cmd(t, &ramp, &mut p);
        t += 1e-3;
    }
    let s0 = p.snapshot();
    out += &format!("start[{}] ", face_of(s0.ground_contact));
    let ext = |t: f64| {
        let mut l = [b; 6];
        for &k in bars {
            l[k] = step(t, 0.0, b, 5.0, 0.26);
        }
        l
    };
    let mut t = 0.0;
    let mut last = s0.ground_contact;
    while t < 6.5 {
        cmd(t, &ext, &mut p);
        let s = p.snapshot();
        if s.ground_contact != last && s.ground_contact.count_ones() == 3 {
            out += &format!("{:.1}:{} ", t, face_of(s.ground_contact));
        }
        last = s.ground_contact;
        t += 1e-3;
    }
    let s1 = p.snapshot();
    out += &format!("| ext[{}] ", face_of(s1.ground_contact));
    let ret = |t: f64| {
        let mut l = [b; 6];
        for &k in bars {
            l[k] = step(t, 0.0, 0.26, 5.0, b);
        }
        l
    };
    let mut t = 0.0;
    while t < 7.0 {
        cmd(t, &ret, &mut p);
        let s = p.snapshot();
        if s.ground_contact != last && s.ground_contact.count_ones() == 3 {
            out += &format!("{:.1}:{} ", t, face_of(s.ground_contact));
        }
        last = s.ground_contact;
        t += 1e-3;
    }
    let s2 = p.snapshot();
    let d = [s2.com_m[0] - s0.com_m[0], s2.com_m[1] - s0.com_m[1]];
    let maxf = s2
        .actuator_forces_n
        .iter()
        .fold(0.0f64, |m, f| m.max(f.abs()));
    out += &format!(
        "| end[{}] d=({:+.3},{:+.3}) |d|={:.3} st={:?} F={:.0}",
        face_of(s2.ground_contact),
        d[0],
        d[1],
        (d[0] * d[0] + d[1] * d[1]).sqrt(),
        s2.actuator_status,
        maxf
    );
    out
}

#[test]
#[ignore = "survey; run with --release -- --ignored --nocapture"]
fn survey_single_and_pair_extensions() {
    let law = match std::env::var("LAW").as_deref() {
        Ok("t") => StringLaw::TensionOnly,
        _ => StringLaw::Bidirectional,
    };
    let base: f32 = std::env::var("BASE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.18);
    let only: Option<usize> = std::env::var("FACE").ok().and_then(|s| s.parse().ok());
    let hull = Hull::of(Robot::paper().nodes()).unwrap();
    let mut actions: Vec<Vec<usize>> = (0..6).map(|k| vec![k]).collect();
    if let Ok(list) = std::env::var("ACTIONS") {
        actions = list
            .split(';')
            .map(|a| {
                a.split(',')
                    .map(|b| b.parse::<usize>().unwrap() - 1)
                    .collect()
            })
            .collect();
    }
    if std::env::var("PAIRS").is_ok() {
        for a in 0..6 {
            for b in a + 1..6 {
                actions.push(vec![a, b]);
            }
        }
    }
    for (fi, f) in hull.faces().iter().enumerate() {
        if only.is_some_and(|o| o != fi) {
            continue;
        }
        let s = f.sorted();
        println!("== face {fi} n{},n{},n{}", s[0] + 1, s[1] + 1, s[2] + 1);
        for a in &actions {
            let name = a
                .iter()
                .map(|k| format!("L{}", k + 1))
                .collect::<Vec<_>>()
                .join("+");
            println!("  {name:6} {}", run(law, s, a, base));
        }
    }
}
