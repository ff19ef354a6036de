//! Ordered parallel concatenation: parts produced on parallel tasks, joined in the order of
//! the parts (never of the threads), each task writing straight into its own slice of the
//! result.
//!
//! Why: a vector filled on one thread (`vec![x; n]`, or parts copied in one after another)
//! first-touches all of its fresh memory there, and for the large arrays of a scene those
//! page faults cost about as much as producing the items. Written in place by the tasks
//! that produce them, the result is faulted in on every thread and copied once.

use rayon::prelude::*;
use std::mem::MaybeUninit;

/// The concatenation of parts `0..parts`, part `i` being the `len(i)` items of `part(i)`.
/// `len` is called once per part; runs of consecutive parts of at least `MIN_TASK` items
/// together are produced on parallel tasks.
///
/// Panics (before the result exists) if the parts of a task yield more or fewer items in
/// all than their lengths announce.
pub fn par_concat<T, I>(parts: usize, len: impl Fn(usize) -> usize + Sync, part: impl Fn(usize) -> I + Sync) -> Vec<T>
where
    T: Send,
    I: Iterator<Item = T>,
{
    // Lengths are summed per task, not kept per part: the instance expansion has tens of
    // thousands of small parts per array.
    const MIN_TASK: usize = 4096;
    let mut runs = Vec::new();
    let (mut first, mut items) = (0, 0usize);
    for i in 0..parts {
        items = items.checked_add(len(i)).expect("par_concat: lengths overflow");
        if items >= MIN_TASK || i + 1 == parts {
            runs.push((items, first..i + 1));
            (first, items) = (i + 1, 0);
        }
    }
    concat_runs(runs, |parts, slots| {
        for i in parts {
            slots.extend(part(i));
        }
    })
}

/// The concatenation of `parts`, in order; the parts are moved into place on parallel tasks
/// (a single part is returned as it is).
pub fn par_concat_vecs<T: Send>(mut parts: Vec<Vec<T>>) -> Vec<T> {
    if parts.len() == 1 {
        return parts.pop().unwrap_or_default();
    }
    let runs = parts.into_iter().map(|p| (p.len(), p)).collect();
    concat_runs(runs, |p, slots| slots.extend(p))
}

/// The slots of the result that one run fills, in order.
struct Slots<'a, T> {
    free: std::slice::IterMut<'a, MaybeUninit<T>>,
}

impl<T> Slots<'_, T> {
    #[inline]
    fn extend(&mut self, items: impl IntoIterator<Item = T>) {
        for x in items {
            self.free.next().expect("parallel concatenation: a part yields more items than its length").write(x);
        }
    }
}

/// The concatenation of `runs`: run `(items, job)` is the `items` items that `fill(job, ..)`
/// writes, on a task of its own (on this thread when there is only one run). Panics if a run
/// writes fewer or more items than it announced.
fn concat_runs<T: Send, J: Send>(runs: Vec<(usize, J)>, fill: impl Fn(J, &mut Slots<'_, T>) + Sync) -> Vec<T> {
    let total = runs.iter().try_fold(0usize, |t, r| t.checked_add(r.0)).expect("parallel concatenation: lengths overflow");
    let mut out: Vec<T> = Vec::with_capacity(total);
    let mut free = &mut out.spare_capacity_mut()[..total];
    let mut jobs = Vec::with_capacity(runs.len());
    for (items, job) in runs {
        let (mine, rest) = free.split_at_mut(items);
        jobs.push((mine, job));
        free = rest;
    }
    let run = |(mine, job): (&mut [MaybeUninit<T>], J)| {
        let mut slots = Slots { free: mine.iter_mut() };
        fill(job, &mut slots);
        assert!(slots.free.len() == 0, "parallel concatenation: a part yields fewer items than its length");
    };
    if jobs.len() >= 2 {
        jobs.into_par_iter().for_each(run);
    } else {
        jobs.into_iter().for_each(run);
    }
    // SAFETY: the runs' slices partition the first `total` slots of `out`, and every run
    // wrote each slot of its slice exactly once: `Slots` hands each slot out once and
    // refuses to write past the slice, and a run that left slots unwritten panicked above,
    // which (from a rayon task too) leaves this function before this line. Items written
    // before a panic are leaked, never dropped twice.
    unsafe { out.set_len(total) };
    out
}

/// Work items per chunk. Fixed, so results never depend on the thread count.
pub const CHUNK: usize = 4096;

/// Runs `f(i)` for i in 0..n in parallel and concatenates the `Some` results in index order.
pub fn par_chunks_ordered<T: Send>(n: usize, f: impl Fn(usize) -> Option<T> + Sync) -> Vec<T> {
    par_chunks_ordered_multi(n, |i, out| {
        if let Some(x) = f(i) {
            out.push(x)
        }
    })
}

/// Like `par_chunks_ordered`, but each item may emit any number of results.
pub fn par_chunks_ordered_multi<T: Send>(n: usize, f: impl Fn(usize, &mut Vec<T>) + Sync) -> Vec<T> {
    let chunks = n.div_ceil(CHUNK);
    let parts: Vec<Vec<T>> = (0..chunks)
        .into_par_iter()
        .map(|c| {
            let mut out = Vec::new();
            for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                f(i, &mut out);
            }
            out
        })
        .collect();
    par_concat_vecs(parts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn par_concat_matches_a_serial_concat() {
        let lens: Vec<usize> = (0..5000).map(|i| (i * 7919) % 13).collect();
        let part = |i: usize| (0..lens[i]).map(move |k| (i * 100 + k) as u32);
        let serial: Vec<u32> = (0..lens.len()).flat_map(part).collect();
        assert_eq!(par_concat(lens.len(), |i| lens[i], part), serial);
        assert!(par_concat(0, |_| 0, |_| std::iter::empty::<u8>()).is_empty());
        assert_eq!(par_concat(2, |_| 0, |_| std::iter::empty::<u8>()), Vec::<u8>::new());
    }

    /// A length function that answers differently when asked again (here: 0 after the first
    /// call) is asked once per part, so the result is still complete.
    #[test]
    fn par_concat_asks_each_length_once() {
        let calls: Vec<AtomicUsize> = (0..3000).map(|_| AtomicUsize::new(0)).collect();
        let len = |i: usize| if calls[i].fetch_add(1, Ordering::Relaxed) == 0 { 5 } else { 0 };
        let got = par_concat(calls.len(), len, |i| (0..5).map(move |k| i * 5 + k));
        assert_eq!(got, (0..15_000).collect::<Vec<_>>());
        assert!(calls.iter().all(|c| c.load(Ordering::Relaxed) == 1));
    }

    #[test]
    #[should_panic(expected = "fewer items than its length")]
    fn par_concat_rejects_a_short_part() {
        par_concat(1, |_| 3, |_| [1u8, 2].into_iter());
    }

    #[test]
    #[should_panic(expected = "more items than its length")]
    fn par_concat_rejects_a_long_part() {
        par_concat(1, |_| 1, |_| [1u8, 2].into_iter());
    }

    /// Lengths that overstate the parts, on parallel tasks: the panic reaches the caller and
    /// no vector with unwritten items is made (items that own memory are leaked, not freed
    /// twice).
    #[test]
    fn par_concat_lying_lengths_panic_on_parallel_tasks() {
        let r = std::panic::catch_unwind(|| {
            par_concat(20_000, |i| if i == 12_345 { 2 } else { 1 }, |i| std::iter::once(format!("item {}", i)))
        });
        assert!(r.is_err());
        let r = std::panic::catch_unwind(|| par_concat(20_000, |_| 1, |i| (0..1 + (i == 19_999) as usize).map(|_| 7u64)));
        assert!(r.is_err());
    }

    #[test]
    fn par_concat_vecs_keeps_the_order() {
        let parts: Vec<Vec<String>> = (0..100).map(|i| (0..i % 7).map(|k| format!("{}.{}", i, k)).collect()).collect();
        let serial: Vec<String> = parts.iter().flatten().cloned().collect();
        assert_eq!(par_concat_vecs(parts), serial);
        assert!(par_concat_vecs(Vec::<Vec<u8>>::new()).is_empty());
        assert_eq!(par_concat_vecs(vec![vec![1u8, 2]]), [1, 2]);
    }
}
