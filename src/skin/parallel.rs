//! Work shared among threads, on Bevy's task pools (not in the paper:
//! §3.5–3.8 unchanged). The skin's build stages (the filter, the
//! anchoring, the smoothing) and a large skin's sweeps cut their work into
//! chunks that read shared inputs and write only their own outputs, so
//! the skin is bit for bit the one-thread result whatever the threads or
//! their timing (tested).
//!
//! The library starts no threads of its own: a [`Workers`] is a Bevy
//! [`TaskPool`] (the plugin's sweeps run on the compute pool, builds on
//! the async compute pool, [`build_pool`]) or [`Serial`] (this thread
//! only: wasm without threads, tests, tools that want one thread).

use bevy::tasks::{AsyncComputeTaskPool, TaskPool, TaskPoolBuilder};
use std::ops::Range;
use std::sync::Mutex;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Threads work may be shared among ([`crate::skin::SkinState::relax_on`],
/// [`crate::skin::grow_on`]): a Bevy [`TaskPool`] or [`Serial`].
pub trait Workers: Sync {
    /// Runs `job` on each of the workers' threads, the calling one among
    /// them, and returns once every run has returned. Running it once on
    /// the calling thread is a valid (serial) run: each run takes whatever
    /// work no other run has taken.
    fn run(&self, job: &(dyn Fn() + Sync));
}

/// The calling thread only: the job runs once, here.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Serial;

impl Workers for Serial {
    fn run(&self, job: &(dyn Fn() + Sync)) {
        job();
    }
}

/// A Bevy task pool: the calling thread and a task for each of the pool's
/// other threads (on a pool of one thread, or on wasm, the calling thread
/// alone).
impl Workers for TaskPool {
    fn run(&self, job: &(dyn Fn() + Sync)) {
        let threads = self.thread_num();
        if threads <= 1 {
            job();
            return;
        }
        self.scope(|s| {
            for _ in 1..threads {
                s.spawn(async move { job() });
            }
            job();
        });
    }
}

/// Most threads [`build_pool`] gives a build where it makes the pool
/// itself: the stages shared are memory-bound, and a build runs beside a
/// game's frames.
pub const MAX_BUILD_THREADS: usize = 8;

/// The pool a build shares its stages among by default
/// ([`crate::skin::grow()`], [`crate::skin::grow_onto`]): Bevy's
/// [`AsyncComputeTaskPool`] (in an app, the one `TaskPoolPlugin` made:
/// builds run beside the frames, off the compute pool the systems use);
/// outside an app, that pool made here with the machine's threads (at most
/// [`MAX_BUILD_THREADS`]; one where threads cannot be started).
pub fn build_pool() -> &'static TaskPool {
    AsyncComputeTaskPool::get_or_init(|| {
        let n = std::thread::available_parallelism().map_or(1, |n| n.get());
        TaskPoolBuilder::new()
            .num_threads(n.clamp(1, MAX_BUILD_THREADS))
            .thread_name("bevy_fauna build".into())
            .build()
    })
}

/// `f` over `0..n` in chunks of `chunk`, the chunks taken by `workers`'
/// threads in turn; the results in order, as one thread would make them.
/// A chunk no run took (a `Workers` that ran nothing) is made here.
pub fn map_chunks<T: Send + Sync>(
    workers: &dyn Workers,
    n: usize,
    chunk: usize,
    f: impl Fn(Range<usize>) -> Vec<T> + Sync,
) -> Vec<T> {
    let chunk = chunk.max(1);
    let count = n.div_ceil(chunk);
    let range = |c: usize| c * chunk..((c + 1) * chunk).min(n);
    let done: Vec<OnceLock<Vec<T>>> = (0..count).map(|_| OnceLock::new()).collect();
    if count > 1 {
        let next = AtomicUsize::new(0);
        workers.run(&|| {
            loop {
                let c = next.fetch_add(1, Ordering::Relaxed);
                if c >= count {
                    break;
                }
                let _ = done[c].set(f(range(c)));
            }
        });
    }
    let mut out = Vec::with_capacity(n);
    for (c, d) in done.into_iter().enumerate() {
        out.extend(d.into_inner().unwrap_or_else(|| f(range(c))));
    }
    out
}

/// `f(start, part)` over `out` cut into parts of `chunk` elements (the
/// last shorter), the parts taken by `workers`' threads in turn; `start`
/// is the part's first index in `out`. A part no run took is done here.
pub fn fill_chunks<T: Send>(
    workers: &dyn Workers,
    out: &mut [T],
    chunk: usize,
    f: impl Fn(usize, &mut [T]) + Sync,
) {
    let chunk = chunk.max(1);
    let parts = out
        .chunks_mut(chunk)
        .enumerate()
        .map(|(i, p)| (i * chunk, p))
        .collect();
    fill_parts(workers, parts, |(start, p)| f(start, p));
}

/// `f` on each of `parts` (disjoint pieces of the outputs, each with
/// whatever says where it lies), taken by `workers`' threads in turn,
/// the first first. A part no run took is done here.
pub fn fill_parts<P: Send>(workers: &dyn Workers, mut parts: Vec<P>, f: impl Fn(P) + Sync) {
    // Taken from the end of the list: reversed, so the first part goes first.
    parts.reverse();
    if parts.len() > 1 {
        let queue = Mutex::new(&mut parts);
        workers.run(&|| {
            loop {
                let part = queue.lock().map(|mut q| q.pop()).unwrap_or(None);
                let Some(p) = part else {
                    break;
                };
                f(p);
            }
        });
    }
    for p in parts.into_iter().rev() {
        f(p);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::anatomy::AnatomyState;
    use crate::skin::{RelaxSettings, SkinState};
    use crate::test_util::Calls;
    use bevy::tasks::TaskPoolBuilder;

    #[test]
    fn chunks_come_out_in_order_whoever_runs_them() {
        let square = |r: Range<usize>| r.map(|i| i * i).collect::<Vec<_>>();
        let want: Vec<usize> = (0..1000).map(|i| i * i).collect();
        let three = TaskPoolBuilder::new().num_threads(3).build();
        for workers in [&three as &dyn Workers, &Serial, &Calls(true), &Calls(false)] {
            assert_eq!(map_chunks(workers, 1000, 7, square), want);
            let mut out = vec![0usize; 1000];
            fill_chunks(workers, &mut out, 7, |start, part| {
                for (k, v) in part.iter_mut().enumerate() {
                    *v = (start + k) * (start + k);
                }
            });
            assert_eq!(out, want);
        }
        assert!(map_chunks(&three, 0, 7, square).is_empty());
    }

    /// The human has handles to cut (each sample's contacts are found on
    /// the threads); at 220 cells its grid is large enough for the filter
    /// to be shared too. Every thread count, and a `Workers` that runs
    /// nothing, grows the one-thread skin.
    #[test]
    fn a_skin_grown_on_threads_is_the_one_thread_skin() {
        use crate::skin::grow::{grow_on, volume::SHARED_FILTER_SAMPLES};
        let (a, params) = crate::test_util::animal("human");
        let (one, one_stats) = grow_on(&a, &params, None, &Serial).unwrap();
        assert!(one_stats.separated_samples > 0, "handles were cut");
        let (none, none_stats) = grow_on(&a, &params, None, &Calls(false)).unwrap();
        assert_eq!(none, one);
        assert_eq!(none_stats.separated_pairs, one_stats.separated_pairs);
        let fine = crate::skin::SkinParams {
            resolution: 220,
            ..params
        };
        let (one, one_stats) = grow_on(&a, &fine, None, &Serial).unwrap();
        let r = one_stats.resolution;
        assert!((r.x * r.y * r.z) as usize >= SHARED_FILTER_SAMPLES, "{r}");
        let pool = TaskPoolBuilder::new().num_threads(3).build();
        let (three, three_stats) = grow_on(&a, &fine, None, &pool).unwrap();
        assert_eq!(three, one);
        assert_eq!(three_stats.separated_samples, one_stats.separated_samples);
    }

    #[test]
    fn a_task_pool_shares_reprojection_and_sweeps_to_the_same_skin() {
        let (a, skin) = crate::test_util::two_armed_skin();
        let threads = TaskPoolBuilder::new().num_threads(3).build();
        let mut pose = a.rest_pose();
        pose.set(
            a.tree.find("l_lower_arm").unwrap(),
            bevy::math::Quat::from_rotation_x(1.5),
        );
        let state = AnatomyState::new(&a, &pose);
        let settings = RelaxSettings::default();
        let mut one = SkinState::new(&skin, &a);
        let mut shared = one.clone();
        for _ in 0..3 {
            for (s, pool) in [(&mut one, None), (&mut shared, Some(&threads))] {
                match pool {
                    Some(p) => {
                        s.reproject_on(&skin, &state.ellipsoids, p);
                        s.relax_on(&skin, &state.ellipsoids, &settings, p)
                    }
                    None => {
                        s.reproject(&skin, &state.ellipsoids);
                        s.relax(&skin, &state.ellipsoids, &settings)
                    }
                };
                s.store_local(&skin, &state.ellipsoids);
            }
            assert_eq!(shared.positions, one.positions);
            assert_eq!(shared.normals, one.normals);
        }
        let moved = one
            .positions
            .iter()
            .zip(&skin.rest_positions)
            .filter(|(p, r)| p.distance(**r) > 0.02)
            .count();
        assert!(moved > 50, "the elbow moved the skin ({moved} points)");
    }
}
