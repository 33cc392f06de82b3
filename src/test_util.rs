//! Helpers shared by the crate's unit tests.

/// Runs a job once on this thread and never on another (a valid,
/// serial run), or not at all: the `Workers` edge cases.
pub struct Calls(pub bool);

impl crate::skin::Workers for Calls {
    fn run(&self, job: &(dyn Fn() + Sync)) {
        if self.0 {
            job();
        }
    }
}

/// A small deterministic generator (SplitMix64) for randomized tests.
pub struct Rng(pub u64);

impl Rng {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Independent reference: nearest point on a (θ, φ) grid of the surface,
/// refined by zooming the grid around the best sample (`n` steps in θ and
/// φ): no Newton iteration, no bisection.
pub fn brute_force_distance(axes: bevy::math::DVec3, p: bevy::math::DVec3, n: usize) -> f64 {
    let surf = |t: f64, f: f64| {
        bevy::math::DVec3::new(t.sin() * f.cos(), t.sin() * f.sin(), t.cos()) * axes
    };
    let (mut t0, mut f0) = (0.0, 0.0);
    let mut best = f64::INFINITY;
    for i in 0..=n {
        for j in 0..n {
            let (t, f) = (
                std::f64::consts::PI * i as f64 / n as f64,
                std::f64::consts::TAU * j as f64 / n as f64,
            );
            let d = (surf(t, f) - p).length();
            if d < best {
                best = d;
                (t0, f0) = (t, f);
            }
        }
    }
    let mut span = std::f64::consts::PI / n as f64 * 2.0;
    for _ in 0..30 {
        let (mut bt, mut bf) = (t0, f0);
        for i in -10..=10 {
            for j in -10..=10 {
                let (t, f) = (t0 + span * i as f64 / 10.0, f0 + span * j as f64 / 10.0);
                let d = (surf(t, f) - p).length();
                if d < best {
                    best = d;
                    (bt, bf) = (t, f);
                }
            }
        }
        (t0, f0) = (bt, bf);
        span *= 0.5;
    }
    best
}

/// The paper's two-armed structure (§4.1), loaded from its part files:
/// the fixture of the model's unit tests (tests may load through the
/// formats; library code below them may not).
pub fn two_armed() -> crate::anatomy::Anatomy {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/animals/two_armed/two_armed.animal.ron"
    );
    crate::anatomy::Anatomy::try_from(
        &crate::parts::load::AnimalParts::load(path).expect("two_armed parses"),
    )
    .expect("two_armed builds")
}

/// The two-armed structure and a coarse skin of it (40 cells, five
/// filter passes, 1 cm anchor distance): the motion tests' fixture.
pub fn two_armed_skin() -> (crate::anatomy::Anatomy, crate::skin::Skin) {
    let a = two_armed();
    let params = crate::skin::SkinParams {
        resolution: 40,
        filter_iterations: 5,
        min_anchor_distance: 0.01,
        ..Default::default()
    };
    let (skin, _) = crate::skin::grow(&a, &params).expect("two_armed grows a skin");
    (a, skin)
}

/// The diagonal of the bounding box of `points`.
pub fn diagonal(points: &[bevy::math::Vec3]) -> f32 {
    let (lo, hi) = crate::skin::point_bounds(points);
    (hi - lo).length()
}

/// A shipped animal of `assets/animals/` (by its folder's name): its
/// anatomy and its skin file's parameters.
pub fn animal(name: &str) -> (crate::anatomy::Anatomy, crate::skin::SkinParams) {
    let path = format!(
        "{}/assets/animals/{name}/{name}.animal.ron",
        env!("CARGO_MANIFEST_DIR")
    );
    let parts = crate::parts::load::AnimalParts::load(&path).expect("parses");
    let params = parts
        .skin
        .as_ref()
        .expect("has a skin")
        .value
        .params
        .clone();
    (
        crate::anatomy::Anatomy::try_from(&parts).expect("builds"),
        params,
    )
}

/// A pose turning every joint about a random axis by up to `max_angle`.
pub fn random_pose(
    anatomy: &crate::anatomy::Anatomy,
    rng: &mut Rng,
    max_angle: f64,
) -> crate::anatomy::Pose {
    let mut pose = anatomy.rest_pose();
    for j in anatomy.tree.joints() {
        let axis = bevy::math::Vec3::new(
            rng.range(-1.0, 1.0) as f32,
            rng.range(-1.0, 1.0) as f32,
            rng.range(-1.0, 1.0) as f32,
        )
        .normalize();
        pose.set(
            j,
            bevy::math::Quat::from_axis_angle(axis, rng.range(-max_angle, max_angle) as f32),
        );
    }
    pose
}
