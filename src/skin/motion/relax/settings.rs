//! Relaxation settings (paper §3.8: the iterations, eq. 16–17's sum, and
//! what this crate adds beside them).

use bevy::reflect::Reflect;

/// From about this many points a skin's sweeps pay for being shared
/// among threads ([`SkinState::relax_on`](super::SkinState::relax_on); the toad has 18,220): below it,
/// waiting for the other threads at every run of blocks costs about what
/// sharing saves. The plugin's default for
/// `FaunaSettings::shared_sweep_points`.
pub const SHARED_SWEEP_POINTS: usize = 8192;

/// How the per-edge displacements of eq. 16 are combined into a step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Reflect)]
#[non_exhaustive]
pub enum SpringSum {
    /// `P += Σ Dp_i / Σ k_i`: the literal sum divided by the total spring
    /// constant of the point's edges (virtual anchor included). Each step
    /// moves a point to a weighted mean of where each edge alone would put
    /// it, so it never overshoots. The default.
    #[default]
    Normalized,
    /// `P += Σ Dp_i` exactly as eq. 17 is written. With `k = 1` every
    /// stretched edge alone would fully correct the point, so several pulling
    /// together overshoot and oscillate; kept for comparison.
    Literal,
}

/// The order in which a sweep steps the points (§3.8 says each point moves
/// by the sum of its edges' displacements, eq. 17, not which positions of
/// its neighbours it reads).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Reflect)]
#[non_exhaustive]
pub enum SweepOrder {
    /// Jacobi: every point reads its neighbours' positions of the previous
    /// iteration. The form [`RelaxSettings::chebyshev`] accelerates.
    Jacobi,
    /// Gauss–Seidel (a deviation from the Jacobi reading, for speed; the
    /// default): points step in place, eight at a time, in the order of a
    /// greedy colouring of the skin's edges (no edge joins two points of a
    /// colour, so the eight of a block never read each other but where a
    /// block spans two colours; within a colour by valence, so a block's
    /// points have as many springs), each reading the neighbours already
    /// stepped in this sweep, and each step carried
    /// [`RelaxSettings::over_relaxation`] times as far (successive
    /// over-relaxation). Same fixed point and the same work per sweep as
    /// Jacobi; unaccelerated, a sweep does on these skins about what 1.2
    /// Jacobi sweeps do; over-relaxed by 1.5, three sweeps end closer to the
    /// converged skin than four Chebyshev-accelerated Jacobi ones or five
    /// plain ones (tested on every menagerie animal in extreme poses).
    /// Only with the normalised sum and without `collide` (the literal
    /// sum, eq. 17 as written, and collision take the Jacobi form).
    #[default]
    GaussSeidel,
}

/// Relaxation settings.
#[derive(Clone, Debug, PartialEq, Reflect)]
pub struct RelaxSettings {
    /// Iterations per frame. The paper found "movement ... is not visible
    /// ... after about five iterations" (§3.8) of plain Jacobi; three
    /// Gauss–Seidel sweeps ([`SweepOrder::GaussSeidel`], the default), or
    /// four Jacobi ones with [`Self::chebyshev`], end closer to the
    /// converged skin than five plain Jacobi ones (see
    /// [`CHEBYSHEV_MARGIN`]).
    pub iterations: u32,
    /// Which positions a point reads in a sweep (see [`SweepOrder`]).
    pub order: SweepOrder,
    /// Successive over-relaxation of the Gauss–Seidel sweeps (a deviation
    /// from eq. 17, for speed): `P_{t+1} = P_t + ω ΣDp / Σk`, each step
    /// carried `ω` times as far. 1 is plain Gauss–Seidel. The default 1.5
    /// makes three sweeps end closer to the converged skin than five plain
    /// Jacobi ones on every menagerie animal in extreme poses, with the
    /// residual falling in every sweep (tested; 1.4 falls short on the
    /// cat, and from 1.6 the human's skin overshoots at a few points).
    /// Only with [`SweepOrder::GaussSeidel`] (so never with the literal
    /// sum).
    pub over_relaxation: f32,
    /// How displacements combine (see [`SpringSum`]).
    pub sum: SpringSum,
    /// Let compressed skin–skin edges push (for wrinkles on fine meshes);
    /// off by default, as the paper found "visually desirable".
    pub wrinkles: bool,
    /// Push skin points out of the ellipsoids of their own and neighbouring
    /// segments after each iteration.
    pub collide: bool,
    /// Crease contact (`skin::motion::contact`): after relaxing, skin near a
    /// bent limb joint that crossed the joint's crease plane on the inner
    /// side is put back, so the inner skin of the two segments stays out
    /// of itself (but for a few pairs at the joint's sides; the module
    /// says what it does not cover). Off by default (the paper has no
    /// skin–skin contact).
    pub contact: bool,
    /// Sleeping (a deviation from §3.8, for speed; metres, 0 = off): a point
    /// whose last step was below this, on skin that moved rigidly with its
    /// neighbours since the last frame, and more than `iterations` springs
    /// from any point that did not, keeps its reprojected position instead
    /// of relaxing; relaxing it would move it by about as little. Idle
    /// parts of an animal then cost only their reprojection. Off while
    /// `collide` is on (a neighbouring segment may move into sleeping skin).
    pub sleep: f32,
    /// Run each sweep eight points at a time with AVX2 and FMA where the
    /// CPU has them (detected at run time; the same steps to rounding;
    /// sleeping points are masked and blocks of eight sleeping ones
    /// skipped). Off takes the portable loop everywhere, for comparison.
    pub simd: bool,
    /// Chebyshev semi-iterative acceleration of the Jacobi sweeps (Wang
    /// 2015, "A Chebyshev semi-iterative approach for accelerating
    /// projective and position-based dynamics"): a deviation from §3.8 like
    /// the normalised sum. Iterate `k + 1` is
    /// `ω_{k+1} (Jacobi(q_k) − q_{k−1}) + q_{k−1}` with `ω_1 = 1`,
    /// `ω_2 = 2 / (2 − ρ²)`, `ω_{k+1} = 4 / (4 − ρ² ω_k)`, `ρ` the bound of
    /// [`SpringTable`](super::SpringTable) on the iteration's spectral radius: the same fixed
    /// point, reached in fewer iterations. Where an extrapolation overshoots
    /// (the residual would rise; the springs are not linear) the sequence
    /// restarts from the plain step, so the residual falls within every
    /// frame. Only with the normalised sum, [`SweepOrder::Jacobi`] and
    /// without `collide`; off is the plain Jacobi form.
    pub chebyshev: bool,
    /// The tissue floor on a model's own mesh (`skin::motion::floor`): after
    /// relaxing, no point comes nearer to a bone of its segments than its
    /// floor, so a bent joint's inner side presses instead of folding onto
    /// the bone. Off by default: it holds the joints and the volume better
    /// than both blends, but the pressed patches still crease and cross
    /// (the module says by how much). Grown skins hold nothing (their
    /// tissue fills them).
    pub tissue_floor: bool,
    /// Delta Mush passes on a model's own mesh (`skin::motion::mush`; 0, the
    /// default, is off; 3 is what the module measured): the relaxed skin
    /// smoothed this many times and each point's rest offset from the
    /// smoothed rest skin put back, so the lumps neighbouring points make
    /// between them go and the artist's surface stays. A display filter
    /// after the state is stored, not in the paper. With
    /// [`Self::tissue_floor`] the two alternate
    /// ([`FLOOR_ROUNDS`](crate::skin::motion::FLOOR_ROUNDS) times).
    pub mush: u32,
}

impl Default for RelaxSettings {
    fn default() -> Self {
        Self {
            iterations: 3,
            order: SweepOrder::GaussSeidel,
            over_relaxation: 1.5,
            sum: SpringSum::Normalized,
            wrinkles: false,
            collide: false,
            contact: false,
            sleep: 1e-6,
            simd: true,
            chebyshev: true,
            tissue_floor: false,
            mush: 0,
        }
    }
}

/// The Chebyshev weights are made from this share of the spectral-radius
/// bound ([`SpringTable`](super::SpringTable)). Springs pull only when stretched, so the
/// linearised bound overshoots: with all of it the cat's points strayed
/// further from the converged skin than under plain Jacobi, and at 0.9 the
/// first extrapolation made the residual rise in nearly every frame (the
/// safeguard then spends a sweep). At 0.7 it almost never rises, and four
/// accelerated iterations end closer to the converged skin than five plain
/// ones on average over every menagerie animal swept through extreme
/// poses (tested; 120 frames of the sweep in release: 5–20 % closer on
/// average and at the furthest point), for four fifths of the sweeps.
pub const CHEBYSHEV_MARGIN: f32 = 0.7;
