//! The build's stages shared among threads (not in the paper: §3.5–3.6
//! unchanged; one large animal's reprojection uses [`fill_parts`] too):
//! work is cut into chunks that read shared inputs and write only their
//! own outputs, so the skin is bit for bit the one-thread build's
//! whatever the threads or their timing (tested).

use crate::skin::{Threads, Workers};
use std::ops::Range;
use std::sync::Mutex;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Most threads a build starts: the stages shared are memory-bound, and a
/// build runs beside a game's frames.
pub const MAX_BUILD_THREADS: usize = 8;

/// The threads a build shares its stages among by default: the machine's
/// (at most [`MAX_BUILD_THREADS`]); one where threads cannot be started
/// (wasm without them).
pub fn build_threads() -> Threads {
    let n = std::thread::available_parallelism().map_or(1, |n| n.get());
    Threads(n.clamp(1, MAX_BUILD_THREADS))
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

    use crate::test_util::Serial as Calls;

    #[test]
    fn chunks_come_out_in_order_whoever_runs_them() {
        let square = |r: Range<usize>| r.map(|i| i * i).collect::<Vec<_>>();
        let want: Vec<usize> = (0..1000).map(|i| i * i).collect();
        for workers in [
            &Threads(3) as &dyn Workers,
            &Threads(1),
            &Calls(true),
            &Calls(false),
        ] {
            assert_eq!(map_chunks(workers, 1000, 7, square), want);
            let mut out = vec![0usize; 1000];
            fill_chunks(workers, &mut out, 7, |start, part| {
                for (k, v) in part.iter_mut().enumerate() {
                    *v = (start + k) * (start + k);
                }
            });
            assert_eq!(out, want);
        }
        assert!(map_chunks(&Threads(2), 0, 7, square).is_empty());
    }

    /// The human has handles to cut (each sample's contacts are found on
    /// the threads); at 220 cells its grid is large enough for the filter
    /// to be shared too. Every thread count, and a `Workers` that runs
    /// nothing, grows the one-thread skin.
    #[test]
    fn a_skin_grown_on_threads_is_the_one_thread_skin() {
        use crate::skin::grow::{grow_on, volume::SHARED_FILTER_SAMPLES};
        let (a, params) = crate::test_util::animal("human");
        let (one, one_stats) = grow_on(&a, &params, None, &Threads(1)).unwrap();
        assert!(one_stats.separated_samples > 0, "handles were cut");
        let (none, none_stats) = grow_on(&a, &params, None, &Calls(false)).unwrap();
        assert_eq!(none, one);
        assert_eq!(none_stats.separated_pairs, one_stats.separated_pairs);
        let fine = crate::skin::SkinParams {
            resolution: 220,
            ..params
        };
        let (one, one_stats) = grow_on(&a, &fine, None, &Threads(1)).unwrap();
        let r = one_stats.resolution;
        assert!((r.x * r.y * r.z) as usize >= SHARED_FILTER_SAMPLES, "{r}");
        let (three, three_stats) = grow_on(&a, &fine, None, &Threads(3)).unwrap();
        assert_eq!(three, one);
        assert_eq!(three_stats.separated_samples, one_stats.separated_samples);
    }
}
