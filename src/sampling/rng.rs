//! Deterministic random streams, the one family of the renderer: a 64-bit hash for keys and
//! a SplitMix64 stream per key, keyed by (seed, stream) — sample i of a generator, a pixel
//! sample, a (receiver, light node) pair of a cut.
//!
//! Every stream is a pure function of its key, never of the thread that runs it, so images
//! are bit-identical at any thread count. [`Rng`] implements `rand::RngCore`, so rand's
//! distributions draw from it too.

use crate::geometry::Vec2;

/// SplitMix64's finaliser: a bijective 64-bit mix with full avalanche.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Hashes a few words into one (order matters).
#[inline]
pub fn hash_words(words: &[u64]) -> u64 {
    let mut h = 0x9e37_79b9_7f4a_7c15u64;
    for &w in words {
        h = mix64(h ^ w.wrapping_add(0x9e37_79b9_7f4a_7c15).wrapping_add(h << 6));
    }
    h
}

/// The seed of one pixel's streams.
#[inline]
pub(super) fn pixel_seed(seed: u64, x: i32, y: i32) -> u64 {
    hash_words(&[seed, (x as u32 as u64) | ((y as u32 as u64) << 32)])
}

/// A SplitMix64 stream keyed by (seed, stream): the state starts at a hash of both and steps
/// by the golden-ratio increment; each output is the state's [`mix64`].
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64, stream: u64) -> Self {
        Rng(mix64(seed.wrapping_add(0x9e37_79b9_7f4a_7c15)) ^ mix64(stream.wrapping_mul(0xd6e8_feb8_6659_fd93).wrapping_add(1)))
    }
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix64(self.0)
    }
    /// Uniform in [0, 1): the top 24 bits, so the value is exactly representable and below 1.
    #[inline]
    pub fn f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }
    #[inline]
    pub fn v2(&mut self) -> Vec2 {
        Vec2::new(self.f32(), self.f32())
    }
}

impl rand::RngCore for Rng {
    fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }
    fn next_u64(&mut self) -> u64 {
        Rng::next_u64(self)
    }
    fn fill_bytes(&mut self, dst: &mut [u8]) {
        for chunk in dst.chunks_mut(8) {
            let b = Rng::next_u64(self).to_le_bytes();
            chunk.copy_from_slice(&b[..chunk.len()]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_uniform_distinct_and_deterministic() {
        let mut a = Rng::new(1, 0);
        let mut b = Rng::new(1, 1);
        let xs: Vec<f32> = (0..100_000).map(|_| a.f32()).collect();
        assert!(xs.iter().all(|&x| (0.0..1.0).contains(&x)));
        // Mean of 1e5 uniforms: standard error 1/sqrt(12e5) ~ 0.0009; 5 sigma.
        let mean = xs.iter().map(|&x| x as f64).sum::<f64>() / xs.len() as f64;
        assert!((mean - 0.5).abs() < 0.0046, "{mean}");
        assert_ne!(a.next_u64(), b.next_u64());
        assert_eq!(Rng::new(7, 3).next_u64(), Rng::new(7, 3).next_u64());
        // rand's distributions draw from it.
        use rand::Rng as _;
        let k: u32 = Rng::new(2, 0).random_range(0..10);
        assert!(k < 10);
    }

    #[test]
    fn pixel_seeds_differ() {
        assert_ne!(pixel_seed(0, 1, 0), pixel_seed(0, 0, 1));
        assert_ne!(pixel_seed(0, 1, 0), pixel_seed(1, 1, 0));
    }
}
