//! Skin build (voxelize, filter, extract, anchor) at the paper's settings
//! and beyond. Run with `cargo bench --bench skin`; figures go in README.
//! One core: the build is single-threaded.

use bevy_fauna::anatomy::Anatomy;
use bevy_fauna::parts::load::AnimalParts;
use bevy_fauna::skin::grow_on;
use bevy_fauna::skin::{Serial, SkinParams, grow};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn animal(name: &str) -> Anatomy {
    let path = format!(
        "{}/assets/animals/{name}/{name}.animal.ron",
        env!("CARGO_MANIFEST_DIR")
    );
    Anatomy::try_from(&AnimalParts::load(path).expect("parts")).expect("anatomy")
}

fn skin_build(c: &mut Criterion) {
    let two_armed = animal("two_armed");
    let cat = animal("cat");
    let mut group = c.benchmark_group("skin_build");
    group.sample_size(10);
    for (label, anatomy, resolution, iterations) in [
        ("two_armed_60_7it", &two_armed, 60, 7),
        ("two_armed_83_5it", &two_armed, 83, 5),
        ("cat_83_5it", &cat, 83, 5),
        ("two_armed_256_5it", &two_armed, 256, 5),
        ("cat_256_5it", &cat, 256, 5),
    ] {
        let params = SkinParams {
            resolution,
            filter_iterations: iterations,
            min_anchor_distance: if std::ptr::eq(anatomy, &cat) {
                0.002
            } else {
                0.01
            },
            ..Default::default()
        };
        let (skin, stats) = grow(anatomy, &params).expect("skin");
        println!(
            "{label}: {} vertices, {} triangles, volume {:?}; stages ms: voxelize {:.2} filter {:.2} separate {:.2} extract {:.2} adapt {:.2} anchor {:.2}",
            skin.len(),
            skin.triangles.len(),
            stats.resolution.to_array(),
            stats.voxelize_ms,
            stats.filter_ms,
            stats.separate_ms,
            stats.extract_ms,
            stats.adapt_ms,
            stats.anchor_ms
        );
        // The build as `grow` runs it (its stages shared among the
        // machine's threads), and on one thread, as the table was made.
        group.bench_function(label, |b| {
            b.iter(|| grow(black_box(anatomy), black_box(&params)).expect("skin"))
        });
        group.bench_function(format!("{label}_one_thread"), |b| {
            b.iter(|| grow_on(black_box(anatomy), black_box(&params), None, &Serial).expect("skin"))
        });
    }
    group.finish();
}

criterion_group!(benches, skin_build);
criterion_main!(benches);
