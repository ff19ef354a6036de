//! Counter-based random streams and ordered parallel loops: the tools that make VPL
//! generation independent of the thread count.

use crate::geometry::Vec2;
use crate::sampling::rng::mix64;
use rayon::prelude::*;

/// A SplitMix64 stream keyed by (seed, stream): sample i of a generator uses stream i.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64, stream: u64) -> Self {
        Rng(mix64(seed.wrapping_add(0x9e37_79b9_7f4a_7c15)) ^ mix64(stream.wrapping_mul(0xd6e8_feb8_6659_fd93).wrapping_add(1)))
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix64(self.0)
    }
    /// Uniform in [0, 1) (24 random bits).
    pub fn f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }
    pub fn v2(&mut self) -> Vec2 {
        Vec2::new(self.f32(), self.f32())
    }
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
    crate::parallel::par_concat_vecs(parts)
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn streams_are_uniform_and_distinct() {
        let mut a = Rng::new(1, 0);
        let mut b = Rng::new(1, 1);
        let xs: Vec<f32> = (0..10_000).map(|_| a.f32()).collect();
        assert!(xs.iter().all(|&x| (0.0..1.0).contains(&x)));
        let mean = xs.iter().sum::<f32>() / xs.len() as f32;
        // Mean of 10k uniforms: standard deviation 0.0029; 0.015 is 5 sigma.
        assert!((mean - 0.5).abs() < 0.015);
        assert_ne!(a.next_u64(), b.next_u64());
        assert_eq!(Rng::new(7, 3).next_u64(), Rng::new(7, 3).next_u64());
    }
}
