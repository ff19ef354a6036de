//! The native BVH's traversal format: uncompressed 8-wide nodes with float child boxes,
//! made once from the builders' compressed tree (obvhs' CWBVH layout), so that a node
//! visit is eight box tests on plain floats instead of decoding 8-bit planes.
//!
//! - The tree's topology, slot order and primitive order are the compressed tree's; only
//!   the boxes change: each child's box is refitted from its triangles and grown by a few
//!   ulps (the quantised ones are looser and cost visits).
//! - Traversal visits what the compressed tree's did, in its order: a node's leaf
//!   primitives first, highest offset first, then its internal children by the ray's
//!   octant (slot `s ^ oct_inv` highest first: children were placed in slots by
//!   direction), depth first. Closest hits and their ties therefore come out as before.
//! - The slab test subtracts the origin before it scales by the reciprocal direction:
//!   scaling first (`plane * inv - o * inv`, the compressed test's form) cancels
//!   catastrophically for a direction component near zero (reciprocal ±1e30), which let
//!   axis-parallel rays through the boxes of triangles they hit.

use super::triangles::Triangles;
use crate::geometry::Vec3;
use obvhs::cwbvh::CwBvh;

/// One 8-wide node: child boxes by slot, and what each slot holds.
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug)]
pub(super) struct Node8 {
    /// `[min_x, max_x, min_y, max_y, min_z, max_z][slot]`; an empty slot has min +inf and
    /// max -inf, which no ray enters.
    pub planes: [[f32; 8]; 6],
    /// Internal slot: its node's index. Leaf slot: its primitives as a bit mask of offsets
    /// from `prim_base`. Empty slot: 0.
    pub child: [u32; 8],
    pub prim_base: u32,
    /// Internal slots.
    pub inner: u8,
}

/// `PERMUTE[x][m]`: bit `p` set where bit `p ^ x` of `m` is: a hit mask by slot turned into
/// one by traversal priority for octant code `x`.
static PERMUTE: [[u8; 256]; 8] = {
    let mut t = [[0u8; 256]; 8];
    let mut x = 0;
    while x < 8 {
        let mut m = 0;
        while m < 256 {
            let mut p = 0;
            let mut out = 0u8;
            while p < 8 {
                if m & (1 << (p ^ x)) != 0 {
                    out |= 1 << p;
                }
                p += 1;
            }
            t[x][m] = out;
            m += 1;
        }
        x += 1;
    }
    t
};

/// Tree depth up to which traversal keeps its stack in a fixed array (7 entries a level at
/// most: every hit internal child but the one visited next).
const INLINE_DEPTH: usize = 36;
pub(super) const INLINE_STACK: usize = 7 * INLINE_DEPTH + 1;

pub(super) struct Bvh8 {
    pub nodes: Vec<Node8>,
    /// Levels of wide nodes (1 for a root alone, 0 for an empty tree).
    pub depth: usize,
    /// Does this CPU have AVX2 (eight boxes in one test)? Detected at build.
    avx2: bool,
}

/// How far each child box is grown, relative to its largest coordinate (about 8 ulps).
const PAD: f32 = 1e-6;

/// A box as (min, max).
type Box3 = (Vec3, Vec3);

const EMPTY: Box3 = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));

fn union(a: Box3, b: Box3) -> Box3 {
    (a.0.min(b.0), a.1.max(b.1))
}

impl Bvh8 {
    /// The float tree of `bvh`, whose primitive `i` is `tris.tris[i]` (BVH leaf order).
    pub fn from_cwbvh(bvh: &CwBvh, tris: &Triangles) -> Bvh8 {
        let template = Node8 { planes: [[f32::INFINITY; 8], [f32::NEG_INFINITY; 8], [f32::INFINITY; 8], [f32::NEG_INFINITY; 8], [f32::INFINITY; 8], [f32::NEG_INFINITY; 8]], child: [0; 8], prim_base: 0, inner: 0 };
        let mut nodes = vec![template; bvh.nodes.len()];
        let depth = if bvh.nodes.is_empty() { 0 } else { convert(bvh, tris, 0, &mut nodes).1 };
        #[cfg(target_arch = "x86_64")]
        let avx2 = std::arch::is_x86_feature_detected!("avx2");
        #[cfg(not(target_arch = "x86_64"))]
        let avx2 = false;
        Bvh8 { nodes, depth, avx2 }
    }
}

/// Fills `out[n]` from compressed node `n` and its subtree; returns the node's box and the
/// subtree's depth.
fn convert(bvh: &CwBvh, tris: &Triangles, n: usize, out: &mut [Node8]) -> (Box3, usize) {
    let c = &bvh.nodes[n];
    let mut node = out[n];
    node.prim_base = c.primitive_base_idx;
    node.inner = c.imask;
    let mut all = EMPTY;
    let mut depth = 0;
    for s in 0..8 {
        let meta = c.child_meta[s];
        if meta == 0 {
            continue;
        }
        let b = if c.imask & (1 << s) != 0 {
            let rank = (c.imask as u32 & ((1u32 << s) - 1)).count_ones();
            let child = (c.child_base_idx + rank) as usize;
            node.child[s] = child as u32;
            let (b, d) = convert(bvh, tris, child, out);
            depth = depth.max(d);
            b
        } else {
            let (offset, count) = ((meta & 31) as u32, (meta >> 5).count_ones());
            node.child[s] = ((1u32 << count) - 1) << offset;
            (0..count).fold(EMPTY, |b, k| {
                let v = tris.tris[(c.primitive_base_idx + offset + k) as usize];
                union(b, (v[0].min(v[1]).min(v[2]), v[0].max(v[1]).max(v[2])))
            })
        };
        all = union(all, b);
        // Padded by PAD of the box's largest coordinate: the watertight triangle test's t
        // is off by a few ulps of the coordinates (not of t), so an exact box can cull a hit
        // at its own surface (a flat box: a floor seen at a grazing angle).
        let pad = Vec3::splat(PAD * b.0.abs().max(b.1.abs()).max_element());
        let b = (b.0 - pad, b.1 + pad);
        for a in 0..3 {
            node.planes[2 * a][s] = b.0[a];
            node.planes[2 * a + 1][s] = b.1[a];
        }
    }
    out[n] = node;
    (all, depth + 1)
}

/// A ray prepared for the slab test: origin and reciprocal direction broadcast, the
/// near plane of each axis (by the direction's sign), the octant code of the slot order.
pub(super) struct SlabRay {
    o: [f32; 3],
    inv: [f32; 3],
    /// Index into `Node8::planes` of each axis' near plane; the far one is the other.
    near: [usize; 3],
    /// The compressed tree's `oct_inv` (obvhs: 4 for x >= 0, 2 for y, 1 for z).
    pub oct_inv: usize,
}

/// Reciprocal that stays finite and keeps the sign convention of obvhs' octant code
/// (`d < 0` is negative, so -0 counts as positive).
#[inline(always)]
fn safe_recip(x: f32) -> f32 {
    const TINY: f32 = 1e-30;
    if x.abs() < TINY {
        if x < 0.0 { -1.0 / TINY } else { 1.0 / TINY }
    } else {
        1.0 / x
    }
}

impl SlabRay {
    #[inline(always)]
    pub fn new(o: Vec3, d: Vec3) -> Self {
        let neg = [d.x < 0.0, d.y < 0.0, d.z < 0.0];
        SlabRay {
            o: o.to_array(),
            inv: [safe_recip(d.x), safe_recip(d.y), safe_recip(d.z)],
            near: [neg[0] as usize, 2 + neg[1] as usize, 4 + neg[2] as usize],
            oct_inv: (if neg[0] { 0 } else { 4 }) | (if neg[1] { 0 } else { 2 }) | (if neg[2] { 0 } else { 1 }),
        }
    }
}

/// The slab exit distance is widened by a few ulps so that rounding never culls a box the
/// ray grazes.
const WIDEN: f32 = 1.0 + 8.0 * f32::EPSILON;

/// Bit `s` set when the ray enters slot `s`'s box within `(0, tmax)`: the box test of one
/// instruction set.
trait BoxTest {
    /// # Safety
    /// The CPU has the instruction set.
    unsafe fn mask(n: &Node8, r: &SlabRay, tmax: f32) -> u32;
}

/// Two halves of four boxes (SSE2, the x86_64 baseline), or plain code elsewhere.
struct Base;

/// Eight boxes at once (AVX2).
#[cfg(target_arch = "x86_64")]
struct Avx2;

impl BoxTest for Base {
    #[inline(always)]
    unsafe fn mask(n: &Node8, r: &SlabRay, tmax: f32) -> u32 {
        node_mask(n, r, tmax)
    }
}

#[cfg(target_arch = "x86_64")]
impl BoxTest for Avx2 {
    #[inline(always)]
    unsafe fn mask(n: &Node8, r: &SlabRay, tmax: f32) -> u32 {
        // SAFETY: the caller's: this CPU has AVX2.
        unsafe { node_mask_avx2(n, r, tmax) }
    }
}

/// [`node_mask`] on eight boxes at once, with the same operations in the same order.
///
/// # Safety
/// The CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn node_mask_avx2(n: &Node8, r: &SlabRay, tmax: f32) -> u32 {
    use std::arch::x86_64::*;
    // SAFETY: AVX2 per the caller; the loads read whole 8-float rows of a 64-aligned node.
    unsafe {
        let mut t0 = _mm256_setzero_ps();
        let mut t1 = _mm256_set1_ps(f32::INFINITY);
        for a in 0..3 {
            let o = _mm256_set1_ps(r.o[a]);
            let inv = _mm256_set1_ps(r.inv[a]);
            let near = _mm256_load_ps(n.planes[r.near[a]].as_ptr());
            let far = _mm256_load_ps(n.planes[r.near[a] ^ 1].as_ptr());
            t0 = _mm256_max_ps(t0, _mm256_mul_ps(_mm256_sub_ps(near, o), inv));
            t1 = _mm256_min_ps(t1, _mm256_mul_ps(_mm256_sub_ps(far, o), inv));
        }
        t1 = _mm256_mul_ps(_mm256_min_ps(t1, _mm256_set1_ps(tmax)), _mm256_set1_ps(WIDEN));
        _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(t0, t1)) as u32
    }
}

/// Bit `s` set when the ray enters slot `s`'s box within `(0, tmax)`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn node_mask(n: &Node8, r: &SlabRay, tmax: f32) -> u32 {
    use std::arch::x86_64::*;
    // SAFETY: SSE2 is part of the x86_64 baseline; the loads read 4 floats at offsets 0 and
    // 4 of 8-float rows of a 64-aligned node (16-aligned).
    unsafe {
        let mut out = 0u32;
        for h in 0..2 {
            let mut t0 = _mm_setzero_ps();
            let mut t1 = _mm_set1_ps(f32::INFINITY);
            for a in 0..3 {
                let o = _mm_set1_ps(r.o[a]);
                let inv = _mm_set1_ps(r.inv[a]);
                let near = _mm_load_ps(n.planes[r.near[a]].as_ptr().add(4 * h));
                let far = _mm_load_ps(n.planes[r.near[a] ^ 1].as_ptr().add(4 * h));
                t0 = _mm_max_ps(t0, _mm_mul_ps(_mm_sub_ps(near, o), inv));
                t1 = _mm_min_ps(t1, _mm_mul_ps(_mm_sub_ps(far, o), inv));
            }
            t1 = _mm_mul_ps(_mm_min_ps(t1, _mm_set1_ps(tmax)), _mm_set1_ps(WIDEN));
            out |= (_mm_movemask_ps(_mm_cmple_ps(t0, t1)) as u32) << (4 * h);
        }
        out
    }
}

#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
fn node_mask(n: &Node8, r: &SlabRay, tmax: f32) -> u32 {
    let mut out = 0;
    for s in 0..8 {
        let mut t0 = 0.0f32;
        let mut t1 = f32::INFINITY;
        for a in 0..3 {
            t0 = t0.max((n.planes[r.near[a]][s] - r.o[a]) * r.inv[a]);
            t1 = t1.min((n.planes[r.near[a] ^ 1][s] - r.o[a]) * r.inv[a]);
        }
        if t0 <= t1.min(tmax) * WIDEN {
            out |= 1 << s;
        }
    }
    out
}

/// What a traversal does at each primitive whose leaf the ray enters: `true` stops it.
pub(super) trait Visit {
    /// The current end of the interval (shrinks as closest hits are found).
    fn tmax(&self) -> f32;
    fn primitive(&mut self, prim: u32) -> bool;
    /// Asks the cache for primitive `prim`'s data, which `primitive` reads soon.
    fn prefetch(&self, prim: u32);
}

/// Asks the cache for the bytes of `x` (a hint; no effect on results).
#[inline(always)]
pub(super) fn prefetch<T>(x: &T) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        let (p, n) = (x as *const T as *const i8, std::mem::size_of::<T>());
        let mut off = 0;
        while off < n {
            // SAFETY: a prefetch is a hint: it never faults and changes no state; SSE is
            // part of the x86_64 baseline. The addresses lie within `x`.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.add(off)) };
            off += 64;
        }
        if n > 1 {
            // The last byte's line too, where `x` straddles one more line than n / 64.
            // SAFETY: as above.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.add(n - 1)) };
        }
    }
}

/// Depth-first traversal of `bvh` in the compressed tree's order (module doc), calling
/// `v` for every primitive of every leaf the ray enters; returns true if `v` stopped it.
#[inline(always)]
pub(super) fn traverse<V: Visit>(bvh: &Bvh8, r: &SlabRay, v: &mut V) -> bool {
    #[cfg(target_arch = "x86_64")]
    if bvh.avx2 {
        // SAFETY: AVX2 was detected on this CPU when the tree was made.
        return unsafe { traverse_avx2(bvh, r, v) };
    }
    // SAFETY: the baseline test needs nothing beyond the target's baseline.
    unsafe { traverse_with::<V, Base>(bvh, r, v) }
}

/// # Safety
/// The CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn traverse_avx2<V: Visit>(bvh: &Bvh8, r: &SlabRay, v: &mut V) -> bool {
    // SAFETY: the caller's.
    unsafe { traverse_with::<V, Avx2>(bvh, r, v) }
}

/// # Safety
/// The CPU has `B`'s instruction set.
#[inline(always)]
unsafe fn traverse_with<V: Visit, B: BoxTest>(bvh: &Bvh8, r: &SlabRay, v: &mut V) -> bool {
    // SAFETY: the caller's.
    unsafe {
        if bvh.depth <= INLINE_DEPTH {
            let mut stack = [0u32; INLINE_STACK];
            walk::<V, B>(bvh, r, v, &mut stack)
        } else {
            let mut stack = vec![0u32; 7 * bvh.depth + 1];
            walk::<V, B>(bvh, r, v, &mut stack)
        }
    }
}

/// # Safety
/// The CPU has `B`'s instruction set.
#[inline(always)]
unsafe fn walk<V: Visit, B: BoxTest>(bvh: &Bvh8, r: &SlabRay, v: &mut V, stack: &mut [u32]) -> bool {
    if bvh.nodes.is_empty() {
        return false;
    }
    let perm = &PERMUTE[r.oct_inv];
    let mut len = 0usize;
    let mut cur = 0usize;
    loop {
        let node = &bvh.nodes[cur];
        // SAFETY: the caller's.
        let hits = unsafe { B::mask(node, r, v.tmax()) };
        // The children's nodes and triangles are fetched while the leaves are tested: the
        // traversal waits on memory more than it computes.
        let mut inner = hits & node.inner as u32;
        while inner != 0 {
            prefetch(&bvh.nodes[node.child[inner.trailing_zeros() as usize] as usize]);
            inner &= inner - 1;
        }
        let mut leaves = hits & !(node.inner as u32);
        let mut prims = 0u32;
        while leaves != 0 {
            prims |= node.child[leaves.trailing_zeros() as usize];
            leaves &= leaves - 1;
        }
        let mut ahead = prims;
        while ahead != 0 {
            v.prefetch(node.prim_base + ahead.trailing_zeros());
            ahead &= ahead - 1;
        }
        while prims != 0 {
            let k = 31 - prims.leading_zeros();
            prims &= !(1 << k);
            if v.primitive(node.prim_base + k) {
                return true;
            }
        }
        // Internal children by priority, lowest pushed first: the highest is popped next.
        let mut order = perm[(hits & node.inner as u32) as usize] as u32;
        while order != 0 {
            let p = order.trailing_zeros() as usize;
            order &= order - 1;
            stack[len] = node.child[p ^ r.oct_inv];
            len += 1;
        }
        if len == 0 {
            return false;
        }
        len -= 1;
        cur = stack[len] as usize;
    }
}
