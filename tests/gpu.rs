//! The GPU skin's compute passes (`skin::gpu`) against the CPU path of the
//! same iteration (plain Jacobi, the normalised sum), on a real device:
//! Mesa's lavapipe here and in CI (software Vulkan on the CPU cores),
//! whatever GPU a machine has elsewhere.
//!
//! Where no adapter can be had the tests say so and pass, unless
//! `FAUNA_GPU_TESTS=require` (CI sets it, having installed lavapipe): then
//! no device is a failure.
#![cfg(feature = "render")]

use bevy::math::Vec3;
use bevy_fauna::anatomy::{Anatomy, AnatomyState};
use bevy_fauna::animation::JointClip;
use bevy_fauna::parts::convert::load_or_grow;
use bevy_fauna::parts::load::AnimalParts;
use bevy_fauna::skin::gpu::{GpuError, GpuRelax, GpuSkinBuffers, GpuSkinData, request_device};
use bevy_fauna::skin::{RelaxSettings, SkinState, SweepOrder};

/// The device, or `None` (said on stderr) where there is none and none is
/// required.
fn device() -> Option<(wgpu::Device, wgpu::Queue)> {
    match request_device() {
        Ok((device, queue, _)) => Some((device, queue)),
        Err(e) if std::env::var("FAUNA_GPU_TESTS").as_deref() == Ok("require") => {
            panic!("FAUNA_GPU_TESTS=require and {e}")
        }
        Err(e) => {
            eprintln!("skipped: {e} (install mesa-vulkan-drivers for lavapipe)");
            None
        }
    }
}

/// The settings both paths run: what the GPU passes implement.
fn jacobi() -> RelaxSettings {
    RelaxSettings {
        order: SweepOrder::Jacobi,
        chebyshev: false,
        sleep: 0.0,
        ..Default::default()
    }
}

fn spec(name: &str) -> String {
    format!(
        "{}/assets/animals/{name}/{name}.animal.ron",
        env!("CARGO_MANIFEST_DIR")
    )
}

/// One animal's skin, anatomy and rest diagonal.
fn animal(name: &str) -> (Anatomy, bevy_fauna::skin::Skin, f32) {
    let parts = AnimalParts::load(spec(name)).unwrap();
    let anatomy = Anatomy::try_from(&parts).unwrap();
    let (skin, _) = load_or_grow(&anatomy, &parts).unwrap().unwrap();
    let (lo, hi) = bevy_fauna::skin::point_bounds(&skin.rest_positions);
    (anatomy, skin, (hi - lo).length())
}

/// Per frame (far apart in a sweep of every joint: each starts far from
/// its answer), the GPU's positions and normals under `settings`, beside
/// the CPU's under each of `cpu` (the same skin, the same frames).
#[expect(clippy::type_complexity, reason = "a test's frames, as they come")]
fn frames(
    (device, queue): &(wgpu::Device, wgpu::Queue),
    relax: &GpuRelax,
    name: &str,
    frames: usize,
    settings: &RelaxSettings,
    cpu: &[RelaxSettings],
) -> (f32, Vec<(Vec<Vec3>, Vec<Vec3>, Vec<SkinState>)>) {
    let (anatomy, skin, diagonal) = animal(name);
    GpuSkinData::supports(settings).unwrap();
    let data = GpuSkinData::new(&skin).unwrap();
    let mut states: Vec<SkinState> = cpu
        .iter()
        .map(|_| SkinState::new(&skin, &anatomy))
        .collect();
    let gpu = GpuSkinBuffers::new(device, relax, &data, &skin, &[&states[0]], settings);
    let clip = JointClip::sweep(&anatomy, 60.0, 0.5);
    let mut pose = anatomy.rest_pose();
    let mut placed = AnatomyState::default();
    let mut out = Vec::new();
    for f in 0..frames {
        clip.sample(clip.duration * (f as f32 + 0.5) / frames as f32, &mut pose);
        placed.update(&anatomy, &pose);
        for (state, s) in states.iter_mut().zip(cpu) {
            state.step(&skin, &placed.ellipsoids, s);
        }
        gpu.write_frames(queue, &data.frames(&states[0], &placed.ellipsoids));
        let mut encoder = device.create_command_encoder(&Default::default());
        gpu.encode(relax, &mut encoder);
        queue.submit([encoder.finish()]);
        let (positions, normals) = gpu.read_back(device, queue, 0).unwrap();
        out.push((positions, normals, states.clone()));
    }
    (diagonal, out)
}

/// Over `frames` frames, the largest distance between the GPU's and the
/// CPU's points under the same settings, over the rest diagonal; the
/// largest angle between their normals (degrees); the NaN count.
fn parity(
    dev: &(wgpu::Device, wgpu::Queue),
    relax: &GpuRelax,
    name: &str,
    frames_: usize,
    settings: &RelaxSettings,
) -> (f32, f32, usize) {
    let (diagonal, run) = frames(
        dev,
        relax,
        name,
        frames_,
        settings,
        std::slice::from_ref(settings),
    );
    let (mut worst, mut worst_angle, mut nan) = (0.0f32, 0.0f32, 0);
    for (positions, normals, cpu) in &run {
        let cpu = &cpu[0];
        nan += positions
            .iter()
            .chain(normals)
            .filter(|p| !p.is_finite())
            .count();
        for (g, c) in positions.iter().zip(&cpu.positions) {
            worst = worst.max(g.distance(*c) / diagonal);
        }
        for (g, c) in normals.iter().zip(&cpu.normals) {
            // (By the cross product: `acos` near 1 is blind below 0.04°.)
            let angle = g.cross(*c).length().atan2(g.dot(*c));
            worst_angle = worst_angle.max(angle.to_degrees());
        }
    }
    (worst, worst_angle, nan)
}

const GROWN: [&str; 6] = ["two_armed", "cat", "bird", "lizard", "toad", "human"];

/// On every grown animal of the menagerie: the GPU's points within 1e-5 of
/// the diagonal of the CPU's under plain Jacobi (the issue asks 1e-4),
/// normals within 0.05°, no NaN. The difference is rounding alone: each
/// point gathers its springs on the GPU, the CPU scatters each spring's
/// reaction to its other end.
#[test]
fn the_gpu_passes_match_the_cpu_jacobi_iteration_on_every_grown_animal() {
    let Some(dev) = device() else {
        return;
    };
    let relax = GpuRelax::new(&dev.0);
    for name in GROWN {
        let (d, angle, nan) = parity(&dev, &relax, name, 4, &jacobi());
        eprintln!("jacobi {name}: {d:.2e} of the diagonal, normals {angle:.4}°, {nan} NaN");
        assert_eq!(nan, 0, "{name}");
        assert!(d < 1e-5, "{name}: {d:e} of the diagonal");
        assert!(angle < 0.05, "{name}: normals {angle}° apart");
    }
}

/// The default order, Gauss–Seidel over-relaxed by 1.5: one dispatch per
/// colour on the GPU, the CPU stepping eight points at a time in the same
/// colour order (a block of eight spanning two colours would read its
/// points' positions from before the block, where the GPU's later colour
/// reads the earlier one's new ones; on these skins they agree to
/// rounding). Within 1e-5 of the diagonal of the CPU's (the issue asks
/// 1e-4); and, the same test the CPU's default has
/// (`tests/menagerie.rs`), at least as close to the converged skin as five
/// plain Jacobi iterations.
#[test]
fn the_gpu_gauss_seidel_sweeps_match_the_cpus_and_converge_as_far() {
    let Some(dev) = device() else {
        return;
    };
    let relax = GpuRelax::new(&dev.0);
    let default = RelaxSettings {
        sleep: 0.0,
        simd: false,
        ..Default::default()
    };
    assert_eq!(default.order, SweepOrder::GaussSeidel);
    let five = RelaxSettings {
        iterations: 5,
        ..jacobi()
    };
    let converged = RelaxSettings {
        iterations: 60,
        ..default.clone()
    };
    for name in GROWN {
        let (diagonal, run) = frames(
            &dev,
            &relax,
            name,
            4,
            &default,
            &[default.clone(), five.clone(), converged.clone()],
        );
        let (mut apart, mut sums) = (0.0f32, [0.0f64; 3]);
        for (positions, _, cpu) in &run {
            for (k, (g, c)) in positions.iter().zip(&cpu[0].positions).enumerate() {
                apart = apart.max(g.distance(*c) / diagonal);
                let goal = cpu[2].positions[k];
                sums[0] += f64::from(g.distance(goal));
                sums[1] += f64::from(c.distance(goal));
                sums[2] += f64::from(cpu[1].positions[k].distance(goal));
            }
        }
        eprintln!(
            "gauss-seidel {name}: {apart:.2e} of the diagonal from the CPU's; from converged, summed: gpu {:.4}, cpu {:.4}, five jacobi {:.4}",
            sums[0], sums[1], sums[2]
        );
        assert!(apart < 1e-5, "{name}: {apart:e} of the diagonal");
        assert!(sums[0] <= sums[2], "{name}: {sums:?}");
    }
}

/// The check can fail: a frame the GPU is not told of (its matrices left
/// at the rest pose's) puts it far from the CPU's skin.
#[test]
fn a_frame_the_gpu_misses_shows() {
    let Some((device, queue)) = device() else {
        return;
    };
    let relax = GpuRelax::new(&device);
    let parts = AnimalParts::load(spec("two_armed")).unwrap();
    let anatomy = Anatomy::try_from(&parts).unwrap();
    let (skin, _) = load_or_grow(&anatomy, &parts).unwrap().unwrap();
    let settings = jacobi();
    let data = GpuSkinData::new(&skin).unwrap();
    let mut cpu = SkinState::new(&skin, &anatomy);
    let gpu = GpuSkinBuffers::new(&device, &relax, &data, &skin, &[&cpu], &settings);
    let rest = AnatomyState::new(&anatomy, &anatomy.rest_pose());
    gpu.write_frames(&queue, &data.frames(&cpu, &rest.ellipsoids));
    let mut pose = anatomy.rest_pose();
    let elbow = anatomy.tree.find("l_lower_arm").unwrap();
    pose.set(elbow, bevy::math::Quat::from_rotation_x(1.2));
    let bent = AnatomyState::new(&anatomy, &pose);
    cpu.step(&skin, &bent.ellipsoids, &settings);
    let mut encoder = device.create_command_encoder(&Default::default());
    gpu.encode(&relax, &mut encoder);
    queue.submit([encoder.finish()]);
    let (positions, _) = gpu.read_back(&device, &queue, 0).unwrap();
    let (lo, hi) = bevy_fauna::skin::point_bounds(&skin.rest_positions);
    let worst = positions
        .iter()
        .zip(&cpu.positions)
        .map(|(g, c)| g.distance(*c))
        .fold(0.0f32, f32::max);
    assert!(worst > 0.01 * (hi - lo).length(), "{worst}");
}

/// What the passes do not implement is refused, named, and so are tables
/// that do not fit the skin: those stay on the CPU.
#[test]
fn unsupported_settings_and_skins_are_named() {
    assert!(GpuSkinData::supports(&RelaxSettings::default()).is_ok());
    let chebyshev = RelaxSettings {
        chebyshev: true,
        ..jacobi()
    };
    assert!(matches!(
        GpuSkinData::supports(&chebyshev),
        Err(GpuError::Unsupported(s)) if s.contains("Chebyshev")
    ));
    let floor = RelaxSettings {
        tissue_floor: true,
        ..jacobi()
    };
    assert!(GpuSkinData::supports(&floor).is_err());
    let parts = AnimalParts::load(spec("two_armed")).unwrap();
    let anatomy = Anatomy::try_from(&parts).unwrap();
    let (mut skin, _) = load_or_grow(&anatomy, &parts).unwrap().unwrap();
    assert!(GpuSkinData::new(&skin).is_ok());
    // A drawing made for another skin.
    let drawing = bevy_fauna::skin::mesh::Drawing {
        vertex_point: vec![0, skin.len() as u32],
        triangles: Vec::new(),
        colors: Vec::new(),
        uvs: Vec::new(),
        points: skin.len(),
    };
    assert!(matches!(
        GpuSkinData::new(&skin).unwrap().with_drawing(&drawing),
        Err(GpuError::Skin(s)) if s.contains("drawing")
    ));
    // Follow terms past the end of their table.
    let n = skin.len();
    skin.follow_first = vec![0; n + 1];
    skin.follow_first[n] = 1;
    assert!(matches!(
        GpuSkinData::new(&skin),
        Err(GpuError::Skin(s)) if s.contains("follow")
    ));
}

/// A herd of cats at default settings without sleeping: the skin packed,
/// the sweep, and each animal's CPU skin.
struct CatHerd {
    anatomy: Anatomy,
    skin: bevy_fauna::skin::Skin,
    diagonal: f32,
    settings: RelaxSettings,
    data: GpuSkinData,
    clip: JointClip,
    cpu: Vec<SkinState>,
}

fn cat_herd(animals: usize) -> CatHerd {
    let (anatomy, skin, diagonal) = animal("cat");
    CatHerd {
        settings: RelaxSettings {
            sleep: 0.0,
            ..Default::default()
        },
        data: GpuSkinData::new(&skin).unwrap(),
        clip: JointClip::sweep(&anatomy, 60.0, 0.5),
        cpu: (0..animals)
            .map(|_| SkinState::new(&skin, &anatomy))
            .collect(),
        anatomy,
        skin,
        diagonal,
    }
}

/// A herd in one dispatch per pass: three cats, each at its own time of
/// the sweep, each within 1e-5 of the diagonal of its own CPU skin; and
/// when the herd is made again with a fourth (an animal joined), the three
/// go on from where they were (`copy_animal`), the newcomer from its start.
#[test]
fn a_herd_moves_in_one_dispatch_each_animal_as_its_own_cpu_skin() {
    let Some((device, queue)) = device() else {
        return;
    };
    let relax = GpuRelax::new(&device);
    let CatHerd {
        anatomy,
        skin,
        diagonal,
        settings,
        data,
        clip,
        mut cpu,
    } = cat_herd(4);
    let starts: Vec<&SkinState> = cpu[..3].iter().collect();
    let mut herd = GpuSkinBuffers::new(&device, &relax, &data, &skin, &starts, &settings);
    assert_eq!(herd.animals(), 3);
    let mut pose = anatomy.rest_pose();
    let mut placed = AnatomyState::default();
    for f in 0..4 {
        if f == 2 {
            // A fourth joins: a new herd, the three copied over.
            let starts: Vec<&SkinState> = cpu.iter().collect();
            let bigger = GpuSkinBuffers::new(&device, &relax, &data, &skin, &starts, &settings);
            let mut encoder = device.create_command_encoder(&Default::default());
            for a in 0..3 {
                bigger.copy_animal(&mut encoder, &herd, a, a);
            }
            queue.submit([encoder.finish()]);
            herd = bigger;
        }
        let mut frames = Vec::new();
        for (a, state) in cpu.iter_mut().take(herd.animals() as usize).enumerate() {
            let t = clip.duration * (0.1 + 0.2 * a as f32 + 0.05 * f as f32);
            clip.sample(t, &mut pose);
            placed.update(&anatomy, &pose);
            state.step(&skin, &placed.ellipsoids, &settings);
            frames.extend(data.frames(state, &placed.ellipsoids));
        }
        herd.write_frames(&queue, &frames);
        let mut encoder = device.create_command_encoder(&Default::default());
        herd.encode(&relax, &mut encoder);
        queue.submit([encoder.finish()]);
        for a in 0..herd.animals() {
            let (positions, _) = herd.read_back(&device, &queue, a).unwrap();
            let apart = positions
                .iter()
                .zip(&cpu[a as usize].positions)
                .map(|(g, c)| g.distance(*c) / diagonal)
                .fold(0.0f32, f32::max);
            assert!(apart < 1e-5, "frame {f}, animal {a}: {apart:e}");
        }
    }
    assert!(herd.read_back(&device, &queue, 4).is_err());
}

/// The device's own time for the passes (`GpuTimer`, timestamp queries at
/// pass boundaries): more iterations of a herd take longer than one; a
/// stretch begun while the last is still in flight goes untimed; nothing
/// is there to read before the device is polled.
#[test]
fn the_timer_reads_the_devices_time_for_the_passes() {
    use bevy_fauna::skin::gpu::GpuTimer;
    let Some(gpu) = device() else { return };
    let (device, queue) = &gpu;
    let Some(mut timer) = GpuTimer::new(device, queue) else {
        eprintln!("skipped: the device has no timestamp queries");
        return;
    };
    let relax = GpuRelax::new(device);
    let (anatomy, skin, _) = animal("cat");
    let data = GpuSkinData::new(&skin).unwrap();
    let state = SkinState::new(&skin, &anatomy);
    let mut pose = AnatomyState::default();
    pose.update(&anatomy, &anatomy.rest_pose());
    let time = |timer: &mut GpuTimer, iterations: u32| {
        let settings = RelaxSettings {
            iterations,
            sleep: 0.0,
            ..Default::default()
        };
        let herd = [&state; 4];
        let buffers = GpuSkinBuffers::new(device, &relax, &data, &skin, &herd, &settings);
        let frames: Vec<[f32; 4]> = (0..4)
            .flat_map(|_| data.frames(&state, &pose.ellipsoids))
            .collect();
        buffers.write_frames(queue, &frames);
        let mut encoder = device.create_command_encoder(&Default::default());
        timer.begin(&mut encoder);
        buffers.encode(&relax, &mut encoder);
        timer.end(&mut encoder);
        queue.submit([encoder.finish()]);
        // A second stretch while the first is in flight: untimed.
        let mut encoder = device.create_command_encoder(&Default::default());
        timer.begin(&mut encoder);
        buffers.encode(&relax, &mut encoder);
        timer.end(&mut encoder);
        queue.submit([encoder.finish()]);
        device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
        let ms = timer
            .take()
            .expect("the stretch's figure, once the device is done");
        assert!(timer.take().is_none(), "one figure per timed stretch");
        ms
    };
    let mut encoder = device.create_command_encoder(&Default::default());
    timer.begin(&mut encoder);
    timer.end(&mut encoder);
    assert!(
        timer.take().is_none(),
        "nothing before it is submitted and polled"
    );
    queue.submit([encoder.finish()]);
    device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let empty = timer.take().expect("an empty stretch is timed too");
    let short = time(&mut timer, 1);
    let long = time(&mut timer, 40);
    assert!(empty >= 0.0 && short > 0.0, "{empty} ms, {short} ms");
    assert!(long > short, "40 iterations {long} ms, one {short} ms");
}

/// A model's own mesh (the husky, bound at the shipped spec's scale):
/// its points' follow terms on the GPU as on the CPU over its deepest
/// clip, in the default order without sleeping, within 1e-5 of the
/// diagonal; and the mesh write through its drawing map puts every drawn
/// vertex (its seams split) where its point is.
#[cfg(feature = "gltf")]
#[test]
fn the_huskys_own_mesh_moves_on_the_gpu_as_on_the_cpu() {
    use bevy_fauna::gltf::{ImportOptions, Model, bind::bind_model};
    use bevy_fauna::skin::gpu::MeshLayout;
    use bevy_fauna::skin::mesh::Drawing;
    let Some(gpu) = device() else { return };
    let (device, queue) = &gpu;
    let relax = GpuRelax::new(device);
    let scale = 0.3;
    let mut model = Model::read(std::path::Path::new(&format!(
        "{}/assets/models/Husky.gltf",
        env!("CARGO_MANIFEST_DIR")
    )))
    .unwrap();
    model.scale(scale);
    let options = ImportOptions {
        scale,
        ..Default::default()
    };
    let b = bind_model(
        &model,
        "husky",
        &options,
        bevy_fauna::parts::DEFAULT_SUBDIVISION,
    )
    .unwrap();
    let (anatomy, skin) = (&b.anatomy, &b.bound.skin);
    assert!(!skin.follow.is_empty(), "the model's shared points follow");
    let drawing = Drawing {
        vertex_point: b.bound.vertex_point.clone(),
        triangles: b.bound.drawn_triangles.clone(),
        colors: Vec::new(),
        uvs: Vec::new(),
        points: skin.len(),
    };
    assert!(drawing.vertex_point.len() > skin.len(), "seams split");
    let data = GpuSkinData::new(skin)
        .unwrap()
        .with_drawing(&drawing)
        .unwrap();
    let settings = RelaxSettings {
        sleep: 0.0,
        ..Default::default()
    };
    let mut cpu = SkinState::new(skin, anatomy);
    let mut buffers = GpuSkinBuffers::new(device, &relax, &data, skin, &[&cpu], &settings);
    let (lo, hi) = bevy_fauna::skin::point_bounds(&skin.rest_positions);
    let diagonal = (hi - lo).length();
    let clip = b.clips.iter().find(|c| c.name == "Gallop_Jump").unwrap();
    let mut pose = anatomy.rest_pose();
    let mut placed = AnatomyState::default();
    // A slab of its own: position then normal, 6 floats a vertex, the
    // mesh from vertex 5 on.
    let (stride, first) = (6u32, 5u32);
    let vertices = drawing.vertex_point.len() as u64;
    let slab = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: (first as u64 + vertices) * stride as u64 * 4,
        usage: wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_SRC
            | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut worst = 0.0f32;
    for f in 0..6 {
        clip.sample(clip.duration * (f as f32 + 0.5) / 6.0, &mut pose);
        placed.update(anatomy, &pose);
        cpu.step(skin, &placed.ellipsoids, &settings);
        buffers.write_frames(queue, &data.frames(&cpu, &placed.ellipsoids));
        let mut encoder = device.create_command_encoder(&Default::default());
        buffers.encode(&relax, &mut encoder);
        let layout = MeshLayout {
            stride,
            position: 0,
            normal: 3,
        };
        buffers.encode_mesh_write(device, &relax, &mut encoder, 0, &slab, first, layout);
        queue.submit([encoder.finish()]);
        let (positions, _) = buffers.read_back(device, queue, 0).unwrap();
        assert!(positions.iter().all(|p| p.is_finite()));
        for (g, c) in positions.iter().zip(&cpu.positions) {
            worst = worst.max(g.distance(*c) / diagonal);
        }
        // The drawn vertices, read from the slab.
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: slab.size(),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(&slab, 0, &staging, 0, slab.size());
        queue.submit([encoder.finish()]);
        staging.slice(..).map_async(wgpu::MapMode::Read, |_| {});
        device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
        let floats: Vec<f32> = staging
            .slice(..)
            .get_mapped_range()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        for (v, &p) in drawing.vertex_point.iter().enumerate() {
            let at = (first as usize + v) * stride as usize;
            let drawn = Vec3::new(floats[at], floats[at + 1], floats[at + 2]);
            assert_eq!(drawn, positions[p as usize], "vertex {v} of point {p}");
        }
        assert!(
            floats[..first as usize * stride as usize]
                .iter()
                .all(|&x| x == 0.0)
        );
    }
    assert!(worst < 1e-5, "{worst:e} of the diagonal");
}

/// An animal of a herd that waits (unseen, or not its turn under level of
/// detail: `GpuSkinData::waiting_into`) is left exactly as it was while the
/// others move on; on its next turn it goes on from there as its CPU skin
/// does.
#[test]
fn a_waiting_animal_is_left_as_it_was() {
    let Some((device, queue)) = device() else {
        return;
    };
    let relax = GpuRelax::new(&device);
    let CatHerd {
        anatomy,
        skin,
        diagonal,
        settings,
        data,
        clip,
        mut cpu,
    } = cat_herd(2);
    let starts: Vec<&SkinState> = cpu.iter().collect();
    let herd = GpuSkinBuffers::new(&device, &relax, &data, &skin, &starts, &settings);
    let mut pose = anatomy.rest_pose();
    let mut placed = AnatomyState::default();
    let mut last: Option<Vec<Vec3>> = None;
    for f in 0..3 {
        // Animal 1 waits in frame 1.
        let waits = f == 1;
        let mut frames = Vec::new();
        for (a, state) in cpu.iter_mut().enumerate() {
            clip.sample(
                clip.duration * (0.2 + 0.3 * f as f32 + 0.1 * a as f32),
                &mut pose,
            );
            placed.update(&anatomy, &pose);
            if a == 1 && waits {
                data.waiting_into(&mut frames);
            } else {
                state.step(&skin, &placed.ellipsoids, &settings);
                data.frames_into(state, &placed.ellipsoids, &mut frames);
            }
        }
        herd.write_frames(&queue, &frames);
        let mut encoder = device.create_command_encoder(&Default::default());
        herd.encode(&relax, &mut encoder);
        queue.submit([encoder.finish()]);
        for (a, state) in cpu.iter().enumerate() {
            let (positions, _) = herd.read_back(&device, &queue, a as u32).unwrap();
            let apart = positions
                .iter()
                .zip(&state.positions)
                .map(|(g, c)| g.distance(*c))
                .fold(0.0f32, f32::max)
                / diagonal;
            assert!(apart < 1e-5, "frame {f}, animal {a}: {apart:e}");
            if a == 1 {
                if waits {
                    assert_eq!(Some(&positions), last.as_ref(), "it waited where it was");
                }
                last = Some(positions);
            }
        }
    }
}
