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
    if args.get(1).map(|s| s == "faces").unwrap_or(false) { faces(args[2].parse().unwrap(), args[3].parse().unwrap()); return; }
    if args.get(1).map(|s| s == "mirror").unwrap_or(false) { mirror(args[2].parse().unwrap()); return; }
    if args.get(1).map(|s| s == "conv").unwrap_or(false) { conv(args[2].parse().unwrap()); return; }
    if args.get(1).map(|s| s == "md").unwrap_or(false) { mirror_detail(); return; }
    if args.get(1).map(|s| s == "sym").unwrap_or(false) { sym(args[2].parse().unwrap()); return; }
    if args.get(1).map(|s| s == "glide").unwrap_or(false) { dbg_glide(); return; }
    if args.get(1).map(|s| s == "incline").unwrap_or(false) { incline(); return; }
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
    let shift: f64 = std::env::var("SHIFT").ok().map(|s| s.parse().unwrap()).unwrap_or(0.0);
    p.translate_horizontally(shift, 0.0);
    for i in 0..60000u64 {
        p.apply_command(&BankCommand { target_length_m: table4(i as f64 * 1e-3) }).unwrap();
        p.advance(1000);
        if (i + 1) % every == 0 {
            let s = p.snapshot();
            println!("{:.2} {:.5} {:.5} {:.5} {:03x}", (i + 1) as f64 * 1e-3, s.com_m[0] - shift, s.com_m[1], s.com_m[2], s.ground_contact);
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

#[allow(dead_code)]
pub fn faces(dt: f64, iters: u32) {
    let cfg = PlantConfig { dt_s: dt, solver_iterations: iters, ..Default::default() };
    let mut p = Plant::new(Robot::paper(), cfg).unwrap();
    p.settle();
    let mut m = MetricsRecorder::new(p.robot().params());
    m.record(&p.snapshot());
    for i in 0..60000u64 {
        p.apply_command(&BankCommand { target_length_m: table4(i as f64 * 1e-3) }).unwrap();
        p.advance(1000);
        m.record(&p.snapshot());
    }
    let r = m.finish();
    let f: Vec<String> = r.faces_visited.iter().map(|f| format!("{}.{}.{}", f[0]+1, f[1]+1, f[2]+1)).collect();
    println!("dt={dt} it={iters} D={:.4} dir={:.1} tips={} path={:.3} peakF={:.0}/{:.0}/{:.0} faces {}", r.distance_m, r.direction_deg, r.tip_overs, r.path_length_m, r.peak_contact_force_n, r.peak_string_tension_n, r.peak_actuator_force_n, f.join(" "));
}

#[allow(dead_code)]
pub fn mirror(dur: f64) {
    let iters: u32 = std::env::var("ITERS").ok().map(|s| s.parse().unwrap()).unwrap_or(4);
    let run = |swap: bool| {
        let mut p = Plant::new(Robot::paper(), PlantConfig { solver_iterations: iters, ..Default::default() }).unwrap();
        p.settle();
        let mut out = Vec::new();
        for i in 0..(dur * 1000.0) as u64 {
            let mut c = table4(i as f64 * 1e-3);
            if swap { c.swap(0, 1); }
            p.apply_command(&BankCommand { target_length_m: c }).unwrap();
            p.advance(1000);
            if (i + 1) % 1000 == 0 { out.push(p.snapshot().com_m); }
        }
        out
    };
    let a = run(false);
    let b = run(true);
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        println!("t={} a={:.6?} b={:.6?} err={:.2e}", i + 1, x, y, ((x[0] + y[0]).powi(2) + (x[1] - y[1]).powi(2) + (x[2] - y[2]).powi(2)).sqrt());
    }
}

#[allow(dead_code)]
pub fn conv(dur: f64) {
    for dt in [1e-3, 5e-4, 2.5e-4] {
        let mut cfg = PlantConfig { dt_s: dt, ..Default::default() };
        if let Ok(v) = std::env::var("VS") { cfg.friction.stiction_velocity_m_s = v.parse().unwrap(); cfg.friction.transition_velocity_m_s = 10.0 * cfg.friction.stiction_velocity_m_s; }
        if let Ok(v) = std::env::var("DS") { cfg.friction.stiction_deformation_m = v.parse().unwrap(); }
        let mut p = Plant::new(Robot::paper(), cfg).unwrap();
        p.settle();
        let c0 = p.snapshot().com_m;
        for i in 0..(dur * 1000.0) as u64 {
            p.apply_command(&BankCommand { target_length_m: table4(i as f64 * 1e-3) }).unwrap();
            p.advance(1000);
        }
        let c = p.snapshot().com_m;
        println!("dt={dt} dur={dur} disp=({:.6}, {:.6}) |d|={:.6} z={:.6}", c[0]-c0[0], c[1]-c0[1], ((c[0]-c0[0]).powi(2)+(c[1]-c0[1]).powi(2)).sqrt(), c[2]);
    }
}

#[allow(dead_code)]
pub fn mirror_detail() {
    for swap in [false, true] {
        let mut p = Plant::paper();
        p.settle();
        let s = p.snapshot();
        println!("swap={swap} start com={:.7?} n11={:.7?} n12={:.7?}", s.com_m, s.nodes_m[10], s.nodes_m[11]);
        for i in 0..1500u64 {
            let mut c = table4(i as f64 * 1e-3);
            if swap { c.swap(0, 1); }
            p.apply_command(&BankCommand { target_length_m: c }).unwrap();
            p.advance(1000);
            if (i + 1) % 100 == 0 {
                let s = p.snapshot();
                let w = p.world();
                let st = |n: usize| if w.node_contacts()[n].anchor.is_some() { "S" } else { "s" };
                println!("  t={:.1} com_x={:+.6} n11x={:+.6} {} n12x={:+.6} {} n5 {} n7 {} ft11={:+.3} ft12={:+.3}", (i+1) as f64*1e-3, s.com_m[0], s.nodes_m[10][0], st(10), s.nodes_m[11][0], st(11), st(4), st(6), s.contact_friction_n[10][0], s.contact_friction_n[11][0]);
            }
        }
    }
}

#[allow(dead_code)]
pub fn sym(iters: u32) {
    let cfg = PlantConfig { solver_iterations: iters, ..Default::default() };
    let mut p = Plant::new(Robot::paper(), cfg).unwrap();
    let r = p.settle();
    let s = p.snapshot();
    println!("it={iters} settle_t={:.3} com_x={:+.2e} dz(n11-n12)={:+.2e} ft=({:+.4},{:+.4}) n1x+n3x={:+.2e}", r.settle_time_s, s.com_m[0], s.nodes_m[10][2]-s.nodes_m[11][2], s.contact_friction_n[10][0], s.contact_friction_n[11][0], s.nodes_m[0][0]+s.nodes_m[2][0]);
}

#[allow(dead_code)]
pub fn dbg_glide() {
    let mut p = Plant::paper();
    p.settle();
    for i in 0..5000u64 {
        p.apply_command(&BankCommand { target_length_m: table4(i as f64 * 1e-3) }).unwrap();
        p.advance(1000);
        if i >= 4995 || i == 3000 || i == 3500 {
            let w = p.world();
            println!("t={:.3}", (i+1) as f64 * 1e-3);
            for n in [4usize, 6, 10] {
                let c = w.node_contacts()[n];
                println!("  n{} v={:.5?} anchor={:?} N={:.3} F={:.4?}", n+1, w.velocities()[n], c.anchor, c.normal_n, c.friction_n);
            }
        }
    }
}

#[allow(dead_code)]
pub fn incline() {
    use sixbar_plant::world::*;
    use sixbar_plant::*;
    let theta: f64 = 41f64.to_radians();
    let g = 9.81;
    let bar = BarSpec { mass_kg: 0.15, min_length_m: 0.18, max_length_m: 0.26, radius_m: 0.01, fixed: false };
    let cfg = WorldConfig { gravity_m_s2: V3::new(g * theta.sin(), 0.0, -g * theta.cos()), string_law: StringLaw::Bidirectional, actuator: ActuatorParams::default(), ground: Some(ContactParams::GROUND), bar_contact: None, friction: FrictionParams::default(), static_mu: 0.9, dynamic_mu: 0.7, solver_iterations: 8, dt_s: 1e-3 };
    let load = 0.5 * 0.15 * g * theta.cos();
    let z = 0.01 - (load / ContactParams::GROUND.stiffness).powf(1.0 / 1.5);
    let mut w = World::new(vec![bar], vec![], vec![V3::new(0.0, -0.09, z), V3::new(0.0, 0.09, z)], cfg).unwrap();
    for i in 0..30 {
        w.step_period(1e-3, 1);
        let c = w.node_contacts()[0];
        println!("{i} x={:.3e} vx={:.3e} vz={:.3e} anchor={:?} N={:.4} F={:.4}", w.positions()[0].x, w.velocities()[0].x, w.velocities()[0].z, c.anchor.map(|a| a[0]), c.normal_n, c.friction_n.x);
    }
}
