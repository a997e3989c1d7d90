//! Criterion benchmarks of the plant: one control period (1 ms) of the settled robot during the
//! first Table 4 window at the default step (eight substeps of 0.125 ms) and, as the baseline
//! measured in the same run, at one 1 ms step; the readings and the snapshot.
//! `cargo bench -p sixbar-plant`.

use criterion::{Criterion, black_box, criterion_group, criterion_main};
use sixbar_hal::BankCommand;
use sixbar_model::Robot;
use sixbar_plant::world::step;
use sixbar_plant::{Plant, PlantConfig};

/// The settled robot 1 s into Table 4's first window (L1 and L6 extending, three ground
/// contacts), at physics step `dt_s`.
fn one_second_in(dt_s: f64) -> Plant {
    let cfg = PlantConfig {
        dt_s,
        ..Default::default()
    };
    let mut p = Plant::new(Robot::paper(), cfg).expect("valid step");
    p.settle();
    for i in 0..1000u64 {
        let l = step(i as f64 * 1e-3, 0.0, 0.18, 5.0, 0.26) as f32;
        p.apply_command(&BankCommand {
            target_length_m: [l, 0.18, 0.18, 0.18, 0.18, l],
        })
        .unwrap();
        p.advance(1000);
    }
    p
}

fn period(c: &mut Criterion) {
    let base = one_second_in(PlantConfig::default().dt_s);
    let cmd = BankCommand {
        target_length_m: [0.2, 0.18, 0.18, 0.18, 0.18, 0.2],
    };
    for (name, start) in [
        ("plant_control_period_1ms", &base),
        ("plant_control_period_1ms_at_1ms_step", &one_second_in(1e-3)),
    ] {
        c.bench_function(name, |b| {
            let mut p = start.clone();
            b.iter(|| {
                p.apply_command(black_box(&cmd)).unwrap();
                p.advance(1000);
            })
        });
    }
    c.bench_function("plant_readings", |b| b.iter(|| black_box(base.readings())));
    c.bench_function("plant_snapshot", |b| b.iter(|| black_box(base.snapshot())));
    c.bench_function("plant_settle", |b| {
        b.iter(|| {
            let mut p = Plant::paper();
            black_box(p.settle())
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = period
}
criterion_main!(benches);
