//! A binned-SAH builder of 8-wide BVHs: top-down, straight into obvhs' CWBVH format.
//!
//! Why: the PLOC build plus the SAH-optimal collapse ([`super::collapse`]) is most of the
//! load of a large scene. This builder does what Embree's BVH8 builder does (Wald 2007's
//! binned SAH; a wide node is grown by splitting its largest child until it has 8): every
//! triangle is binned once per binary level and nothing is collapsed afterwards, which makes
//! it the quickest builder.
//!
//! It is the default only where few triangles are large ([`super::policy::choose_builder`]),
//! because its trees are not always as good: where large and small triangles mix, both the
//! greedy growth of wide nodes and the top-down centroid splits lose against PLOC's
//! agglomerative clustering. (Figures, and the growth rules tried: MEASUREMENTS.md,
//! "BVH builders".)
//!
//! Each wide node starts as one child holding all of its triangles; the child with the
//! largest surface area and more than one triangle is split by the best of 32 bins per axis
//! (8 below 1,024 triangles, 4 below 32; from 1,024 triangles the bins hold a quarter of
//! them, see [`SAMPLE_FROM`]), until there are 8 children or none can be split. Children
//! of at most three triangles become leaf slots, the others wide nodes of their own. A wide
//! node over at most 8 triangles takes one per child straight away, which is where growing
//! would end (a large share of the splits). The partition is in place on one
//! array of references. Large ranges are binned on parallel tasks (bin bounds and counts
//! are min/max/sums, exact in any order), and the top wide levels' subtrees are built on
//! parallel tasks laid out in a fixed order ([`super::wide::layout`]), so the tree is the
//! same at any thread count.
//!
//! Coincident or nearly coincident triangles have no useful SAH split; they (and anything
//! below [`MAX_SAH_DEPTH`] wide levels) are split at the object median, which keeps the
//! tree within the traversal's 32-entry stack.

use super::wide::{layout, quantise, set_internal, set_leaf, Internal, Wide, WideSource};
use glam::{Vec3A, Vec4};
use obvhs::aabb::Aabb;
use obvhs::cwbvh::CwBvh;
use rayon::prelude::*;

/// Most triangles in one leaf slot (the node format's limit).
const MAX_LEAF: usize = 3;
/// Bins per axis for large ranges.
const BINS: usize = 32;
/// Ranges at least this large are binned on parallel tasks, in chunks of `PAR_BIN / 4`.
const PAR_BIN: usize = 1 << 15;
/// Wide levels whose subtrees are built on parallel tasks (up to 8^3 tasks).
const PAR_LEVELS: u32 = 3;
/// Below this many wide levels every split is an object median (log8 depth from there).
const MAX_SAH_DEPTH: u32 = 20;

/// One triangle's box, with its index in the spare fourth lanes: the low 16 bits as
/// `lo.w`, the high 16 as `hi.w`, both as float values. (Raw index bits there would be
/// denormal floats, and every SSE operation on a box would take a microcode assist.)
#[derive(Clone, Copy)]
struct Ref {
    lo: Vec4,
    hi: Vec4,
}

impl Ref {
    fn new(i: u32, lo: Vec3A, hi: Vec3A) -> Ref {
        Ref { lo: lo.extend((i & 0xffff) as f32), hi: hi.extend((i >> 16) as f32) }
    }
    #[inline(always)]
    fn id(&self) -> u32 {
        self.lo.w as u32 | (self.hi.w as u32) << 16
    }
    /// Twice the box centre (the factor 2 cancels in binning).
    #[inline(always)]
    fn centroid(&self) -> Vec3A {
        Vec3A::from_vec4(self.lo + self.hi)
    }
    #[inline(always)]
    fn aabb(&self) -> Aabb {
        Aabb { min: Vec3A::from_vec4(self.lo), max: Vec3A::from_vec4(self.hi) }
    }
}

/// Half the surface area; 0 for an empty box (whose min exceeds its max).
fn half_area(b: &Aabb) -> f32 {
    let d = (b.max - b.min).max(Vec3A::ZERO);
    (d.x + d.y) * d.z + d.x * d.y
}

/// Builds a CWBVH over the primitive `boxes` (non-empty, finite); `primitive_indices` index
/// `boxes`.
pub(super) fn build_cwbvh(boxes: &[Aabb]) -> CwBvh {
    let mut refs: Vec<Ref> = boxes.par_iter().enumerate().map(|(i, b)| Ref::new(i as u32, b.min, b.max)).collect();
    let (bounds, cent) = refs
        .par_chunks(PAR_BIN / 4)
        .map(bounds_of)
        .reduce(|| (Aabb::empty(), Aabb::empty()), |a, b| (a.0.union(&b.0), a.1.union(&b.1)));
    let root = Task { refs: &mut refs, bounds, cent, depth: 0 };
    let (nodes, primitive_indices) = layout(&Builder(std::marker::PhantomData), root, PAR_LEVELS);
    CwBvh { nodes, primitive_indices, total_aabb: bounds, exact_node_aabbs: None, uses_spatial_splits: false }
}

/// Box of the references and box of their centroids.
fn bounds_of(refs: &[Ref]) -> (Aabb, Aabb) {
    let (mut b, mut c) = (Aabb::empty(), Aabb::empty());
    for r in refs {
        b = b.union(&r.aabb());
        c.extend(r.centroid());
    }
    (b, c)
}

/// A subtree to build: its references, their box, their centroids' box, its wide depth.
struct Task<'a> {
    refs: &'a mut [Ref],
    bounds: Aabb,
    cent: Aabb,
    depth: u32,
}

/// A child of the wide node being grown: `refs[start..end]` of its task.
#[derive(Clone, Copy)]
struct Kid {
    start: usize,
    end: usize,
    bounds: Aabb,
    cent: Aabb,
    area: f32,
}

/// The builder over one reference array (`Task`s borrow disjoint parts of it).
struct Builder<'a>(std::marker::PhantomData<&'a ()>);

impl<'a> WideSource for Builder<'a> {
    type Node = Task<'a>;

    fn wide(&self, t: Task<'a>, prims: &mut Vec<u32>) -> Wide<Task<'a>> {
        let Task { refs, bounds, cent, depth } = t;
        let mut kids = [Kid { start: 0, end: refs.len(), bounds, cent, area: half_area(&bounds) }; 8];
        let mut n = 1;
        if refs.len() <= 8 {
            // Growing would end with one triangle per child anyway: skip the splits.
            for (i, (k, r)) in kids.iter_mut().zip(refs.iter()).enumerate() {
                let (b, c) = (r.aabb(), r.centroid());
                *k = Kid { start: i, end: i + 1, bounds: b, cent: Aabb { min: c, max: c }, area: half_area(&b) };
            }
            n = refs.len();
        }
        while n < 8 {
            // The largest child that can be split (first of equals, for determinism).
            let mut pick = None;
            let mut best = f32::NEG_INFINITY;
            for (i, k) in kids[..n].iter().enumerate() {
                if k.end - k.start > 1 && k.area > best {
                    (pick, best) = (Some(i), k.area);
                }
            }
            let Some(i) = pick else { break };
            let k = kids[i];
            let (mid, l, r) = split(&mut refs[k.start..k.end], &k.cent, depth >= MAX_SAH_DEPTH);
            kids[i] = Kid { start: k.start, end: k.start + mid, bounds: l.0, cent: l.1, area: half_area(&l.0) };
            kids[n] = Kid { start: k.start + mid, end: k.end, bounds: r.0, cent: r.1, area: half_area(&r.0) };
            n += 1;
        }
        let kids = &kids[..n];
        let mut boxes = [Aabb::empty(); 8];
        for (b, k) in boxes.iter_mut().zip(kids) {
            *b = k.bounds;
        }
        let all_leaves = kids.iter().all(|k| k.end - k.start <= MAX_LEAF);
        let (mut node, by_slot) = quantise(&bounds, &boxes[..n], all_leaves);

        // Hand each child its own part of `refs` (the ranges tile it), in order of start.
        let mut order = [0u8; 8];
        for (i, o) in order.iter_mut().enumerate().take(n) {
            *o = i as u8;
        }
        order[..n].sort_unstable_by_key(|&i| kids[i as usize].start);
        let mut parts: [&'a mut [Ref]; 8] = Default::default();
        let mut rest = refs;
        for &i in &order[..n] {
            let k = &kids[i as usize];
            let (a, b) = rest.split_at_mut(k.end - k.start);
            parts[i as usize] = a;
            rest = b;
        }

        let mut internal = Internal::new();
        let prim_start = prims.len();
        for (s, &j) in by_slot.iter().enumerate() {
            if j == u8::MAX {
                continue;
            }
            let (k, part) = (&kids[j as usize], std::mem::take(&mut parts[j as usize]));
            if part.len() <= MAX_LEAF {
                set_leaf(&mut node, s, prims.len() - prim_start, part.len());
                prims.extend(part.iter().map(Ref::id));
            } else {
                set_internal(&mut node, s);
                internal.push(Task { refs: part, bounds: k.bounds, cent: k.cent, depth: depth + 1 });
            }
        }
        Wide { node, internal }
    }
}

/// Ranges up to this size are split by a full sweep over sorted centroids (exact SAH).
/// Larger ones are binned: sweeping larger ranges was slower and gave no better trees.
const SWEEP_MAX: usize = 4;
/// Ranges below this are binned into `BINS / 4` bins: the bins' set-up and sweep cost
/// more than the binning itself on small ranges, and the trees were no worse.
const FEW_BINS_BELOW: usize = 1024;
/// Ranges below this are binned into `BINS / 8` bins: fewer instructions in the build for
/// trees about as good.
const FEWEST_BINS_BELOW: usize = 32;

/// Ranges at least this large choose their split from the bins of every `SAMPLE_STRIDE`-th
/// reference only; the partition then gathers the exact boxes of both sides. Sampling saves
/// build instructions at the cost of slightly worse trees where a few large triangles go
/// unsampled (the bunny's ground); 1,024 is where the saving levels off.
const SAMPLE_FROM: usize = 1024;
const SAMPLE_STRIDE: usize = 4;

/// Bins of one range along the three axes.
struct Bins<const N: usize> {
    n: [[u32; N]; 3],
    b: [[Aabb; N]; 3],
}

impl<const N: usize> Bins<N> {
    fn new() -> Self {
        Bins { n: [[0; N]; 3], b: [[Aabb::empty(); N]; 3] }
    }

    fn merge(mut self, o: Self) -> Self {
        for a in 0..3 {
            for i in 0..N {
                self.n[a][i] += o.n[a][i];
                self.b[a][i] = self.b[a][i].union(&o.b[a][i]);
            }
        }
        self
    }
}

/// Maps centroids to bins: `bin = floor((c - origin) * scale)`, clamped to the last bin.
#[derive(Clone, Copy)]
struct Binning {
    origin: Vec3A,
    scale: Vec3A,
    last: Vec3A,
}

impl Binning {
    /// The bins of `c` on the three axes (lane 3 is junk).
    #[inline(always)]
    fn bins(&self, c: Vec3A) -> [i32; 4] {
        // One truncating SIMD conversion: the value is in 0..=last, so no saturation is
        // needed (glam's `as_uvec3` converts lane by lane with range checks).
        let v = ((c - self.origin) * self.scale).min(self.last);
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{__m128, _mm_cvttps_epi32};
            // SAFETY: SSE2 is part of the x86_64 baseline; __m128i and [i32; 4] have the same layout.
            unsafe { std::mem::transmute(_mm_cvttps_epi32(__m128::from(v))) }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            [v.x as i32, v.y as i32, v.z as i32, 0]
        }
    }

    /// Bins every `stride`-th reference of `refs`.
    fn fill<const N: usize>(&self, refs: &[Ref], stride: usize) -> Bins<N> {
        // Two sets of bins for alternate references: neighbours often fall in the same bin,
        // and one set would chain every update on the previous one's store.
        let (mut even, mut odd) = (Bins::new(), Bins::new());
        let mut it = refs.iter().step_by(stride);
        while let Some(a) = it.next() {
            self.add(&mut even, a);
            let Some(b) = it.next() else { break };
            self.add(&mut odd, b);
        }
        even.merge(odd)
    }

    #[inline(always)]
    fn add<const N: usize>(&self, bins: &mut Bins<N>, r: &Ref) {
        let k = self.bins(r.centroid());
        let b = r.aabb();
        for a in 0..3 {
            // (`& (N - 1)` is a no-op on the bin, which is below N, a power of two; it lets
            // the compiler drop the bounds checks.)
            let k = k[a] as usize & (N - 1);
            bins.n[a][k] += 1;
            bins.b[a][k] = bins.b[a][k].union(&b);
        }
    }
}

/// Result of a split: where the right part starts, and each part's (box, centroid box).
type Split = (usize, (Aabb, Aabb), (Aabb, Aabb));

/// Splits `refs` (at least two) in place into `[..mid]` and `[mid..]`, both non-empty.
fn split(refs: &mut [Ref], cent: &Aabb, median: bool) -> Split {
    let n = refs.len();
    let ext = cent.max - cent.min;
    if !median && ext.max_element() > 0.0 {
        let s = if n <= SWEEP_MAX {
            Some(sweep_split(refs))
        } else if n < FEWEST_BINS_BELOW {
            binned_split::<{ BINS / 8 }>(refs, cent)
        } else if n < FEW_BINS_BELOW {
            binned_split::<{ BINS / 4 }>(refs, cent)
        } else {
            binned_split::<BINS>(refs, cent)
        };
        if let Some(s) = s {
            return s;
        }
    }
    // Object median along the widest centroid axis (any order if all centroids coincide).
    let axis = ext.max_position();
    let mid = n / 2;
    if ext[axis] > 0.0 {
        refs.select_nth_unstable_by(mid, |a, b| a.centroid()[axis].total_cmp(&b.centroid()[axis]));
    }
    let (l, r) = refs.split_at(mid);
    let (l, r) = if n >= PAR_BIN { rayon::join(|| bounds_of(l), || bounds_of(r)) } else { (bounds_of(l), bounds_of(r)) };
    (mid, l, r)
}

/// The exact SAH split of a small range: sorted by centroid on each axis, every cut tried.
fn sweep_split(refs: &mut [Ref]) -> Split {
    let n = refs.len();
    debug_assert!((2..=SWEEP_MAX).contains(&n));
    if n == 2 {
        // Every axis gives the same one-and-one split.
        return (1, bounds_of(&refs[..1]), bounds_of(&refs[1..]));
    }
    let mut cent = [Vec3A::ZERO; SWEEP_MAX];
    for (c, r) in cent.iter_mut().zip(refs.iter()) {
        *c = r.centroid();
    }
    let mut best = (f32::INFINITY, 0, 1);
    let mut orders = [[0u8; SWEEP_MAX]; 3];
    for (a, order) in orders.iter_mut().enumerate() {
        // Insertion sort by centroid; stable, so equal centroids keep their order.
        let order = &mut order[..n];
        for i in 0..n {
            let key = cent[i][a];
            let mut j = i;
            while j > 0 && cent[order[j - 1] as usize][a] > key {
                order[j] = order[j - 1];
                j -= 1;
            }
            order[j] = i as u8;
        }
        let mut right = [0.0f32; SWEEP_MAX];
        let mut b = Aabb::empty();
        for k in (1..n).rev() {
            b = b.union(&refs[order[k] as usize].aabb());
            right[k] = half_area(&b) * (n - k) as f32;
        }
        let mut b = Aabb::empty();
        for k in 1..n {
            b = b.union(&refs[order[k - 1] as usize].aabb());
            let cost = half_area(&b) * k as f32 + right[k];
            if cost < best.0 {
                best = (cost, a, k);
            }
        }
    }
    let (_, axis, mid) = best;
    let mut sorted = [refs[0]; SWEEP_MAX];
    for (dst, &i) in sorted.iter_mut().zip(&orders[axis][..n]) {
        *dst = refs[i as usize];
    }
    refs.copy_from_slice(&sorted[..n]);
    let (l, r) = refs.split_at(mid);
    (mid, bounds_of(l), bounds_of(r))
}

/// The best binned SAH split over `N` bins per axis, or `None` if all centroids fall in
/// one bin.
fn binned_split<const N: usize>(refs: &mut [Ref], cent: &Aabb) -> Option<Split> {
    let n = refs.len();
    let ext = cent.max - cent.min;
    // Just under N / ext, so that the largest centroid lands in bin N - 1, not N (0 on flat
    // axes, and where the extent is so small that the scale would overflow).
    let scale = Vec3A::splat(N as f32 * (1.0 - 1e-6)) / ext;
    let scale = Vec3A::select(ext.cmpgt(Vec3A::ZERO) & scale.is_finite_mask(), scale, Vec3A::ZERO);
    let binning = Binning { origin: cent.min, scale, last: Vec3A::splat((N - 1) as f32) };
    let stride = if n >= SAMPLE_FROM { SAMPLE_STRIDE } else { 1 };
    let bins: Bins<N> = if n >= PAR_BIN {
        refs.par_chunks(PAR_BIN / 4).map(|c| binning.fill(c, stride)).reduce(Bins::new, Bins::merge)
    } else {
        binning.fill(refs, stride)
    };
    let binned: u32 = bins.n[0].iter().sum();

    // Sweep: SAH cost of splitting before bin i, on each axis; the least wins (the first
    // axis and bin of equals).
    let mut best: Option<(f32, usize, usize)> = None;
    for a in 0..3 {
        if scale[a] == 0.0 {
            continue;
        }
        let mut right_cost = [0.0f32; N];
        let (mut b, mut c) = (Aabb::empty(), 0u32);
        for i in (1..N).rev() {
            b = b.union(&bins.b[a][i]);
            c += bins.n[a][i];
            right_cost[i] = half_area(&b) * c as f32;
        }
        let (mut b, mut c) = (Aabb::empty(), 0u32);
        for i in 1..N {
            b = b.union(&bins.b[a][i - 1]);
            c += bins.n[a][i - 1];
            if c == 0 || c == binned {
                continue;
            }
            let cost = half_area(&b) * c as f32 + right_cost[i];
            if best.is_none_or(|(bc, _, _)| cost < bc) {
                best = Some((cost, a, i));
            }
        }
    }
    let (_, axis, at) = best?;

    // Partition in place, gathering each side's centroid box on the way, and (when only a
    // sample was binned) each side's box. Branching, not branch-free: neighbours mostly go
    // the same way.
    let sampled = stride > 1;
    let at = at as i32;
    let (mut i, mut j) = (0, n);
    let (mut lc, mut rc) = (Aabb::empty(), Aabb::empty());
    let (mut lb, mut rb) = (Aabb::empty(), Aabb::empty());
    while i < j {
        let c = refs[i].centroid();
        if binning.bins(c)[axis] < at {
            lc.extend(c);
            if sampled {
                lb = lb.union(&refs[i].aabb());
            }
            i += 1;
        } else {
            if sampled {
                rb = rb.union(&refs[i].aabb());
            }
            j -= 1;
            refs.swap(i, j);
            rc.extend(c);
        }
    }
    if !sampled {
        let at = at as usize;
        lb = bins.b[axis][..at].iter().fold(Aabb::empty(), |a, b| a.union(b));
        rb = bins.b[axis][at..].iter().fold(Aabb::empty(), |a, b| a.union(b));
    }
    Some((i, (lb, lc), (rb, rc)))
}

#[cfg(test)]
mod tests {
    use super::super::wide::testing::{assert_thread_count_independent, boxes, check, grid};
    use super::*;
    use obvhs::triangle::Triangle;

    #[test]
    fn complete_and_enclosing() {
        for n in [1, 2, 3, 4, 9, 1000, 150_000] {
            let tris = grid(n);
            check(&tris, &build_cwbvh(&boxes(&tris)), true);
        }
    }

    #[test]
    fn coincident_triangles() {
        // 100,000 copies of one triangle: no SAH split exists; object medians keep the tree
        // shallow enough for obvhs' validation (and its traversal stack).
        let t = Triangle { v0: Vec3A::ZERO, v1: Vec3A::X, v2: Vec3A::Y };
        let tris = vec![t; 100_000];
        check(&tris, &build_cwbvh(&boxes(&tris)), true);
    }

    #[test]
    fn thread_count_independent() {
        let b = boxes(&grid(120_000));
        assert_thread_count_independent(|| build_cwbvh(&b));
    }
}
