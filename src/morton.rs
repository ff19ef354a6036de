//! 63-bit Morton codes (21 bits per axis, each 3-bit digit `x<<2 | y<<1 | z`, digit 0 the
//! most significant): the one encoder of the point octrees (`cluster::octree`) and the BVH
//! builder's pair ordering (`accel::paired`).

/// Bits per axis.
pub const BITS: u32 = 21;

/// Spreads the low 21 bits of `v` so that bit i moves to bit 3i.
#[inline]
pub fn spread3(v: u32) -> u64 {
    let mut x = (v as u64) & 0x1f_ffff;
    x = (x | (x << 32)) & 0x001f_0000_0000_ffff;
    x = (x | (x << 16)) & 0x001f_0000_ff00_00ff;
    x = (x | (x << 8)) & 0x100f_00f0_0f00_f00f;
    x = (x | (x << 4)) & 0x10c3_0c30_c30c_30c3;
    x = (x | (x << 2)) & 0x1249_2492_4924_9249;
    x
}

/// The inverse of [`spread3`].
#[inline]
pub fn compact3(v: u64) -> u32 {
    let mut x = v & 0x1249_2492_4924_9249;
    x = (x | (x >> 2)) & 0x10c3_0c30_c30c_30c3;
    x = (x | (x >> 4)) & 0x100f_00f0_0f00_f00f;
    x = (x | (x >> 8)) & 0x001f_0000_ff00_00ff;
    x = (x | (x >> 16)) & 0x001f_0000_0000_ffff;
    x = (x | (x >> 32)) & 0x1f_ffff;
    x as u32
}

/// The code of grid cell (x, y, z), each below 2^21.
#[inline]
pub fn encode(x: u32, y: u32, z: u32) -> u64 {
    (spread3(x) << 2) | (spread3(y) << 1) | spread3(z)
}

/// The 3-bit octant digit `j` (0 = top) of a code.
#[inline]
pub fn digit(code: u64, j: u32) -> u64 {
    (code >> (3 * (BITS - 1 - j))) & 7
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_is_the_naive_interleave_and_compact_inverts_it() {
        let mut r = crate::sampling::rng::Rng::new(1, 0);
        for _ in 0..10_000 {
            let v = (r.next_u64() & 0x1f_ffff) as u32;
            let s = spread3(v);
            let naive = (0..21).fold(0u64, |acc, i| acc | (((v >> i) & 1) as u64) << (3 * i));
            assert_eq!(s, naive);
            assert_eq!(compact3(s), v);
        }
        assert_eq!(encode(0x1f_ffff, 0x1f_ffff, 0x1f_ffff), (1u64 << 63) - 1);
        assert_eq!(digit(encode(1 << 20, 0, 1 << 20), 0), 0b101);
        assert_eq!((encode(1, 0, 0), encode(0, 1, 0), encode(0, 0, 1)), (0b100, 0b010, 0b001));
    }
}
