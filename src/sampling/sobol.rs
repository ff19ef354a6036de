//! Owen-scrambled, padded 2D Sobol points (Burley 2020, "Practical Hash-based Owen Scrambling").
//!
//! Each dimension (or 2D dimension pair) uses the first two Sobol dimensions — a (0,2)
//! sequence — with its own hash-based nested uniform (Owen) scramble, and its own
//! Owen-shuffled sample order, so dimensions are decorrelated. Only two generator matrices
//! are needed, yet every 2D projection is well stratified for power-of-two sample counts.

/// Sobol dimension 0: the van der Corput sequence in base 2 (bits reversed).
#[inline]
fn sobol_dim0(i: u32) -> u32 {
    i.reverse_bits()
}

/// Sobol dimension 1 (primitive polynomial x + 1, all m_k = 1): direction numbers
/// v_0 = 2^31, v_k = v_{k-1} ^ (v_{k-1} >> 1); the point is the XOR of v_k over the set
/// bits k of `i`, taken a byte at a time from [`DIM1_BYTES`]: the scrambled index has all
/// 32 bits in play, and a loop over them was a hot spot of path tracing (MEASUREMENTS.md).
#[inline]
fn sobol_dim1(i: u32) -> u32 {
    let t = &DIM1_BYTES;
    t[0][(i & 0xff) as usize] ^ t[1][((i >> 8) & 0xff) as usize] ^ t[2][((i >> 16) & 0xff) as usize] ^ t[3][(i >> 24) as usize]
}

/// `DIM1_BYTES[k][b]`: the XOR of the direction numbers v_{8k+j} over the set bits j of b.
static DIM1_BYTES: [[u32; 256]; 4] = {
    let mut v = [0u32; 32];
    v[0] = 1 << 31;
    let mut k = 1;
    while k < 32 {
        v[k] = v[k - 1] ^ (v[k - 1] >> 1);
        k += 1;
    }
    let mut t = [[0u32; 256]; 4];
    let mut byte = 0;
    while byte < 4 {
        let mut b = 0;
        while b < 256 {
            let mut j = 0;
            while j < 8 {
                if b & (1 << j) != 0 {
                    t[byte][b] ^= v[8 * byte + j];
                }
                j += 1;
            }
            b += 1;
        }
        byte += 1;
    }
    t
};

/// Laine–Karras style hash permutation: bijective on 32 bits and each output bit depends
/// only on input bits of lower or equal significance (the property Owen scrambling needs
/// on reversed bits).
#[inline]
fn laine_karras_permutation(mut x: u32, seed: u32) -> u32 {
    x = x.wrapping_add(seed);
    x ^= x.wrapping_mul(0x6c50_b47c);
    x ^= x.wrapping_mul(0xb82f_1e52);
    x ^= x.wrapping_mul(0xc7af_e638);
    x ^= x.wrapping_mul(0x8d22_f6e6);
    x
}

/// Nested uniform scramble of a 32-bit fixed-point value in [0,1) (Owen scrambling).
#[inline]
fn nested_uniform_scramble(x: u32, seed: u32) -> u32 {
    laine_karras_permutation(x.reverse_bits(), seed).reverse_bits()
}

#[inline]
fn to_unit(x: u32) -> f32 {
    // Top 24 bits: exact in f32 and strictly below 1.
    (x >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// One Owen-scrambled 1D value: sample `index` of the stream keyed by `seed`.
#[inline]
pub(super) fn owen_1d(index: u32, seed: u64) -> f32 {
    let s0 = seed as u32;
    let s1 = (seed >> 32) as u32;
    let i = nested_uniform_scramble(index, s0);
    to_unit(nested_uniform_scramble(sobol_dim0(i), s1))
}

/// One Owen-scrambled 2D point: sample `index` of the stream keyed by `seed`.
#[inline]
pub(super) fn owen_2d(index: u32, seed: u64) -> [f32; 2] {
    let h = super::rng::mix64(seed);
    let i = nested_uniform_scramble(index, seed as u32);
    let x = nested_uniform_scramble(sobol_dim0(i), (seed >> 32) as u32);
    let y = nested_uniform_scramble(sobol_dim1(i), h as u32);
    [to_unit(x), to_unit(y)]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first 2^m points of a (0,2)-sequence put exactly one point in every elementary
    /// interval of area 2^-m; Owen scrambling preserves that. Checked for all shapes.
    #[test]
    fn owen_2d_is_a_0_2_net() {
        for m in [4u32, 6, 8] {
            let n = 1u32 << m;
            for seed in [1u64, 0xdead_beef_1234, 42] {
                let pts: Vec<[f32; 2]> = (0..n).map(|i| owen_2d(i, seed)).collect();
                for kx in 0..=m {
                    let (nx, ny) = (1u32 << kx, 1u32 << (m - kx));
                    let mut cells = vec![0u32; n as usize];
                    for p in &pts {
                        let cx = (p[0] * nx as f32) as u32;
                        let cy = (p[1] * ny as f32) as u32;
                        cells[(cy * nx + cx) as usize] += 1;
                    }
                    assert!(cells.iter().all(|&c| c == 1), "m={m} kx={kx} seed={seed}");
                }
            }
        }
    }

    #[test]
    fn owen_1d_is_stratified() {
        let n = 64u32;
        let mut cells = vec![0; n as usize];
        for i in 0..n {
            cells[(owen_1d(i, 99) * n as f32) as usize] += 1;
        }
        assert!(cells.iter().all(|&c| c == 1));
    }

    #[test]
    fn sobol_dim1_tables_match_the_bit_loop() {
        let bit_loop = |mut i: u32| {
            let (mut v, mut r) = (1u32 << 31, 0u32);
            while i != 0 {
                if i & 1 != 0 {
                    r ^= v;
                }
                i >>= 1;
                v ^= v >> 1;
            }
            r
        };
        let mut x = 0x9e37_79b9u32;
        for i in (0..4096).chain([u32::MAX, 1 << 31, 0x8000_0001]) {
            assert_eq!(sobol_dim1(i), bit_loop(i), "{i}");
            x = x.wrapping_mul(0x2c1b_3c6d).wrapping_add(0x297a_2d39);
            assert_eq!(sobol_dim1(x), bit_loop(x), "{x}");
        }
    }

    #[test]
    fn sobol_dim1_known_values() {
        // Direction numbers m = 1, 3, 5, 15 (Joe–Kuo dimension 2), natural (not Gray) order.
        let expect = [0.0, 0.5, 0.75, 0.25, 0.625, 0.125, 0.375, 0.875];
        for (i, e) in expect.iter().enumerate() {
            assert_eq!(sobol_dim1(i as u32) as f64 / 4294967296.0, *e);
        }
    }
}
