//! The CPU's side of the GPU skin (`skin::gpu`) against the CPU skin, on a
//! herd of 100 cats: per frame, the herd's matrices made and written and
//! its passes recorded and submitted (one dispatch per pass for all of
//! them), against 100 CPU relaxation steps. The device's own time is not
//! measured here (on a machine without a GPU the device is lavapipe, on
//! the same cores). Run with `cargo bench --bench gpu`; without a device
//! it says so and measures the CPU skin alone.

use bevy_fauna::anatomy::{Anatomy, AnatomyState};
use bevy_fauna::animation::JointClip;
use bevy_fauna::parts::convert::load_or_grow;
use bevy_fauna::parts::load::AnimalParts;
use bevy_fauna::skin::gpu::{GpuRelax, GpuSkinBuffers, GpuSkinData, request_device};
use bevy_fauna::skin::{RelaxSettings, SkinState};
use criterion::{Criterion, criterion_group, criterion_main};

const HERD: usize = 100;

fn herd(c: &mut Criterion) {
    let spec = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/animals/cat/cat.animal.ron"
    );
    let parts = AnimalParts::load(spec).expect("parts");
    let anatomy = Anatomy::try_from(&parts).expect("anatomy");
    let (skin, _) = load_or_grow(&anatomy, &parts)
        .expect("skin")
        .expect("a skin file");
    let settings = RelaxSettings::default();
    let clip = JointClip::sweep(&anatomy, 60.0, 0.5);
    // Each cat's ellipsoids at its own time of the clip.
    let placed: Vec<AnatomyState> = (0..HERD)
        .map(|i| {
            let mut pose = anatomy.rest_pose();
            clip.sample(clip.duration * i as f32 / HERD as f32, &mut pose);
            AnatomyState::new(&anatomy, &pose)
        })
        .collect();
    let mut group = c.benchmark_group("herd_of_100_cats");
    group.sample_size(10);
    let mut states: Vec<SkinState> = (0..HERD).map(|_| SkinState::new(&skin, &anatomy)).collect();
    group.bench_function("cpu_skin", |b| {
        b.iter(|| {
            for (s, p) in states.iter_mut().zip(&placed) {
                s.step(&skin, &p.ellipsoids, &settings);
            }
        })
    });
    match request_device() {
        Err(e) => println!("no GPU device ({e}): the GPU's CPU side not measured"),
        Ok((device, queue, info)) => {
            println!("device: {} ({:?})", info.name, info.device_type);
            let relax = GpuRelax::new(&device);
            let data = GpuSkinData::new(&skin).expect("packed");
            let starts: Vec<&SkinState> = states.iter().collect();
            let buffers = GpuSkinBuffers::new(&device, &relax, &data, &skin, &starts, &settings);
            group.bench_function("gpu_skin_cpu_side", |b| {
                b.iter(|| {
                    let mut frames = Vec::new();
                    for (s, p) in states.iter().zip(&placed) {
                        data.frames_into(s, &p.ellipsoids, &mut frames);
                    }
                    buffers.write_frames(&queue, &frames);
                    let mut encoder = device.create_command_encoder(&Default::default());
                    buffers.encode(&relax, &mut encoder);
                    queue.submit([encoder.finish()]);
                });
                // The device's work, outside the measured loop.
                let _ = device.poll(wgpu::PollType::wait_indefinitely());
            });
        }
    }
    group.finish();
}

criterion_group!(benches, herd);
criterion_main!(benches);
