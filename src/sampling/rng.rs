//! Deterministic random streams: a 64-bit hash for seeding and PCG32 (O'Neill 2014) per stream.
//!
//! Every stream is a pure function of (seed, pixel, sample index, ...), never of the thread that
//! runs it, so images are bit-identical at any thread count.

use rand::RngCore;
use rand_pcg::Pcg32;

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

/// Maps 32 random bits to [0, 1): the top 24 bits, so the result is exactly representable
/// and strictly below 1.
#[inline]
fn u32_to_unit_f32(u: u32) -> f32 {
    (u >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// A PCG32 stream. Two streams with different `(seed, stream)` are independent.
#[derive(Clone, Debug)]
pub struct Rng(Pcg32);

impl Rng {
    pub fn new(seed: u64, stream: u64) -> Self {
        Rng(Pcg32::new(mix64(seed), stream))
    }
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        self.0.next_u32()
    }
    /// Uniform in [0, 1).
    #[inline]
    pub fn uniform(&mut self) -> f32 {
        u32_to_unit_f32(self.0.next_u32())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_is_in_unit_interval_and_deterministic() {
        let mut a = Rng::new(7, 3);
        let mut b = Rng::new(7, 3);
        let mut sum = 0.0f64;
        for _ in 0..100_000 {
            let x = a.uniform();
            assert_eq!(x.to_bits(), b.uniform().to_bits());
            assert!((0.0..1.0).contains(&x));
            sum += x as f64;
        }
        // Mean of 1e5 uniforms: standard error 1/sqrt(12e5) ~ 0.0009; 5 sigma.
        assert!((sum / 1e5 - 0.5).abs() < 0.0046);
        assert!(u32_to_unit_f32(u32::MAX) < 1.0);
    }

    #[test]
    fn pixel_seeds_differ() {
        assert_ne!(pixel_seed(0, 1, 0), pixel_seed(0, 0, 1));
        assert_ne!(pixel_seed(0, 1, 0), pixel_seed(1, 1, 0));
    }
}
