//! Criterion benchmarks of the plant: one control period (1 ms) of the settled robot during the
//! first Table 4 window, the readings and the snapshot. `cargo bench -p sixbar-plant`.

use criterion::{Criterion, black_box, criterion_group, criterion_main};
use sixbar_hal::BankCommand;
use sixbar_plant::Plant;
use sixbar_plant::world::step;

fn period(c: &mut Criterion) {
    let mut base = Plant::paper();
    base.settle();
    // 1 s into Table 4's first window: L1 and L6 extending, three ground contacts
    for i in 0..1000u64 {
        let l = step(i as f64 * 1e-3, 0.0, 0.18, 5.0, 0.26) as f32;
        base.apply_command(&BankCommand {
            target_length_m: [l, 0.18, 0.18, 0.18, 0.18, l],
        })
        .unwrap();
        base.advance(1000);
    }
    let cmd = BankCommand {
        target_length_m: [0.2, 0.18, 0.18, 0.18, 0.18, 0.2],
    };
    c.bench_function("plant_control_period_1ms", |b| {
        let mut p = base.clone();
        b.iter(|| {
            p.apply_command(black_box(&cmd)).unwrap();
            p.advance(1000);
        })
    });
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
