use sixbar_hal::BankCommand;
use sixbar_plant::{Plant, PlantConfig, StringLaw, metrics::MetricsRecorder};
use sixbar_plant::world::step;
use sixbar_model::Robot;

const T4: [&str; 6] = ["+-000000+-00", "00+-00000000", "0000+-00+-00", "000000+-00+-", "0000000000+-", "+-0000000000"];

fn table4(t: f64) -> [f32; 6] {
    let w = ((t / 5.0).floor() as usize).min(11);
    let t0 = w as f64 * 5.0;
    core::array::from_fn(|k| {
        let c = T4[k].as_bytes()[w];
        (match c { b'+' => step(t, t0, 0.18, t0 + 5.0, 0.26), b'-' => step(t, t0, 0.26, t0 + 5.0, 0.18), _ => 0.18 }) as f32
    })
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(|s| s == "trace").unwrap_or(false) { trace(args[2].parse().unwrap(), args[3].parse().unwrap(), args[4].parse().unwrap()); return; }
    if args.get(1).map(|s| s == "settle").unwrap_or(false) { settle_only(args[2].parse().unwrap(), args[3].parse().unwrap()); return; }
    if args.get(1).map(|s| s == "perf").unwrap_or(false) { physics_only(args[2].parse().unwrap(), args[3].parse().unwrap()); return; }
    let dt: f64 = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(5e-4);
    let iters: u32 = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(4);
    let dur: f64 = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(60.0);
    let law = if args.get(4).map(|s| s == "t").unwrap_or(false) { StringLaw::TensionOnly } else { StringLaw::Bidirectional };
    let cfg = PlantConfig { dt_s: dt, solver_iterations: iters, string_law: law, ..Default::default() };
    let mut p = Plant::new(Robot::paper(), cfg).unwrap();
    let t = std::time::Instant::now();
    let r = p.settle();
    eprintln!("settle {:?}", t.elapsed());
    println!("{:#?}", r);
    let mut m = MetricsRecorder::new(p.robot().params());
    m.record(&p.snapshot());
    let t = std::time::Instant::now();
    let n = (dur * 1000.0) as u64;
    let mut maxf = 0.0f64;
    for i in 0..n {
        let tt = i as f64 * 1e-3;
        let _r = p.readings();
        p.apply_command(&BankCommand { target_length_m: table4(tt) }).unwrap();
        p.advance(1000);
        let s = p.snapshot();
        maxf = maxf.max(s.bar_length_error_m);
        m.record(&s);
        if i % 5000 == 4999 { println!("t={:.1} com={:?} contact={:012b} F={:?}", tt+0.001, s.com_m.map(|c| (c*1000.0).round()/1000.0), s.ground_contact, s.actuator_forces_n.map(|f| f.round())); }
    }
    let el = t.elapsed();
    eprintln!("gait {:?} RTF {:.0}", el, dur / el.as_secs_f64());
    println!("{:#?}", m.finish());
    println!("max bar len err {maxf:e}");
}

#[allow(dead_code)]
pub fn physics_only(dt: f64, iters: u32) {
    let cfg = PlantConfig { dt_s: dt, solver_iterations: iters, ..Default::default() };
    let mut p = Plant::new(Robot::paper(), cfg).unwrap();
    p.settle();
    let t = std::time::Instant::now();
    for i in 0..60000u64 {
        p.apply_command(&BankCommand { target_length_m: table4(i as f64 * 1e-3) }).unwrap();
        p.advance(1000);
    }
    let el = t.elapsed();
    eprintln!("physics only dt={dt} it={iters}: {:?} RTF {:.0}", el, 60.0 / el.as_secs_f64());
    let t = std::time::Instant::now();
    for _ in 0..10000 { std::hint::black_box(p.readings()); }
    eprintln!("readings {:?}", t.elapsed() / 10000);
    let t = std::time::Instant::now();
    for _ in 0..10000 { std::hint::black_box(p.snapshot()); }
    eprintln!("snapshot {:?}", t.elapsed() / 10000);
}

#[allow(dead_code)]
pub fn trace(dt: f64, iters: u32, every: u64) {
    let cfg = PlantConfig { dt_s: dt, solver_iterations: iters, ..Default::default() };
    let mut p = Plant::new(Robot::paper(), cfg).unwrap();
    p.settle();
    for i in 0..60000u64 {
        p.apply_command(&BankCommand { target_length_m: table4(i as f64 * 1e-3) }).unwrap();
        p.advance(1000);
        if (i + 1) % every == 0 {
            let s = p.snapshot();
            println!("{:.2} {:.5} {:.5} {:.5} {:03x}", (i + 1) as f64 * 1e-3, s.com_m[0], s.com_m[1], s.com_m[2], s.ground_contact);
        }
    }
}

#[allow(dead_code)]
pub fn settle_only(dt: f64, iters: u32) {
    let cfg = PlantConfig { dt_s: dt, solver_iterations: iters, ..Default::default() };
    let mut p = Plant::new(Robot::paper(), cfg).unwrap();
    let r = p.settle();
    let s = p.snapshot();
    println!("dt={dt} it={iters} relax {:.3} settle {:.3} com {:.6?} spacing {:.6?} n5 {:.6?}", r.relax_time_s, r.settle_time_s, s.com_m, r.bar_pair_spacing_m, s.nodes_m[4]);
}
