//! What recording costs the writer thread: one tick's four messages (state, command,
//! intent, truth) serialised and written into a zstd-chunked MCAP file in memory.

use criterion::{criterion_group, criterion_main, Criterion};
use shm_types::messages::{CommandMsg, IntentMsg, PlantStateMsg};
use teleop_record::{Recorder, RecordingInfo, Truth};

fn tick(c: &mut Criterion) {
    let info = RecordingInfo::new("bench", "lockstep", 1000.0, "planar");
    let mut file = std::io::Cursor::new(Vec::with_capacity(1 << 28));
    let mut rec = Recorder::new(&mut file, &info).unwrap();
    let mut k = 0u64;
    c.bench_function("record one tick (4 messages)", |b| {
        b.iter(|| {
            k += 1;
            let x = k as f64 * 1e-3;
            let mut s = PlantStateMsg {
                sequence: k,
                time: x,
                publish_ns: k * 1000,
                ..Default::default()
            };
            s.joint_positions = [x.sin(), x.cos(), 0.3 * x, 0.1, -x, 1.0 / (1.0 + x)];
            s.wrench_sensor = [x.cos() * 3.1, 0.2, -9.81 + x.sin(), 0.01, 0.02, x];
            let mut i = IntentMsg {
                sequence: k,
                time: x,
                ..Default::default()
            };
            for (j, p) in i.state_probs.iter_mut().take(6).enumerate() {
                *p = (x + j as f64).sin().abs() / 6.0;
            }
            let cmd = CommandMsg {
                sequence: k,
                time: x,
                joint_velocities: [x.sin() * 0.01; 6],
                ..Default::default()
            };
            rec.state(&s).unwrap();
            rec.command(&cmd).unwrap();
            rec.intent(&i).unwrap();
            rec.truth(
                &Truth {
                    sequence: k,
                    time: x,
                    ..Default::default()
                },
                k * 1000,
            )
            .unwrap();
        })
    });
}

criterion_group!(benches, tick);
criterion_main!(benches);
