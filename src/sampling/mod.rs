//! Sample generation: per-pixel deterministic streams, warping functions and tabulated
//! distributions.
//!
//! A [`Sampler`] is positioned at (pixel, sample index) with [`Sampler::start_pixel_sample`];
//! it then hands out dimensions in the order they are asked for. Every value is a pure
//! function of (seed, pixel, sample index, dimension), so the image does not depend on how
//! pixels are split among threads.

mod distrib;
pub mod rng;
pub mod sobol;
pub mod warp;

pub use distrib::{Distribution1D, Distribution2D};
pub use rng::Rng;

use crate::diag::{Diagnostics, Error, FileLoc, Result};
use crate::geometry::Vec2;

/// The sample generators bicluster has. Every pbrt-v3 sampler name maps to one of them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum SamplerKind {
    /// Owen-scrambled padded Sobol (Burley 2020): stratified in every 2D projection.
    Sobol,
    /// Independent uniform numbers (PCG32), pbrt-v3's `random`.
    Random,
}

impl SamplerKind {
    pub fn name(self) -> &'static str {
        match self {
            SamplerKind::Sobol => "sobol",
            SamplerKind::Random => "random",
        }
    }

    /// Maps a pbrt-v3 sampler name; low-discrepancy samplers other than `sobol` are
    /// served by the Owen-scrambled Sobol sampler, with a warning saying so.
    pub fn from_pbrt_name(name: &str, loc: Option<&FileLoc>, diags: &mut Diagnostics) -> Result<SamplerKind> {
        match name {
            "sobol" => Ok(SamplerKind::Sobol),
            "random" => Ok(SamplerKind::Random),
            "halton" | "02sequence" | "lowdiscrepancy" | "zerotwosequence" | "maxmindist" | "stratified" => {
                diags.warn(
                    loc,
                    format!("sampler \"{}\": bicluster uses its Owen-scrambled Sobol sampler in its place", name),
                )?;
                Ok(SamplerKind::Sobol)
            }
            _ => {
                let msg = format!(
                    "unknown sampler \"{}\" (known: sobol, random, halton, 02sequence, lowdiscrepancy, zerotwosequence, maxmindist, stratified)",
                    name
                );
                Err(Error::at_opt(loc, msg))
            }
        }
    }
}

/// What every pixel's sampler is made from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct SamplerSettings {
    pub kind: SamplerKind,
    pub spp: u32,
    pub seed: u64,
}

/// A per-thread sampler; cheap to create and to reposition.
#[derive(Clone, Debug)]
pub struct Sampler {
    kind: SamplerKind,
    seed: u64,
    pixel_seed: u64,
    index: u32,
    dim: u32,
    rng: Rng,
}

impl Sampler {
    pub fn new(settings: &SamplerSettings) -> Self {
        Sampler { kind: settings.kind, seed: settings.seed, pixel_seed: 0, index: 0, dim: 0, rng: Rng::new(0, 0) }
    }

    /// Positions the sampler at sample `index` of pixel `(x, y)`; dimension 0 comes next.
    #[inline]
    pub fn start_pixel_sample(&mut self, x: i32, y: i32, index: u32) {
        self.start(rng::pixel_seed(self.seed, x, y), index);
    }

    /// Positions the sampler on a stream that belongs to no pixel (e.g. VPL generation):
    /// `stream` and `index` together name the sample.
    pub fn start_stream(&mut self, stream: u64, index: u32) {
        self.start(rng::hash_words(&[self.seed, 0x5354_5245_414d, stream]), index);
    }

    /// Sample `index` of the streams seeded by `pixel_seed`, at dimension 0.
    #[inline]
    fn start(&mut self, pixel_seed: u64, index: u32) {
        self.pixel_seed = pixel_seed;
        self.index = index;
        self.dim = 0;
        if self.kind == SamplerKind::Random {
            self.rng = Rng::new(self.pixel_seed, index as u64);
        }
    }

    #[inline]
    fn dim_seed(&mut self) -> u64 {
        let d = self.dim;
        self.dim += 1;
        rng::mix64(self.pixel_seed ^ (d as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15))
    }

    #[inline]
    pub fn get_1d(&mut self) -> f32 {
        match self.kind {
            SamplerKind::Sobol => {
                let s = self.dim_seed();
                sobol::owen_1d(self.index, s)
            }
            SamplerKind::Random => self.rng.f32(),
        }
    }

    #[inline]
    pub fn get_2d(&mut self) -> Vec2 {
        match self.kind {
            SamplerKind::Sobol => {
                let s = self.dim_seed();
                Vec2::from(sobol::owen_2d(self.index, s))
            }
            SamplerKind::Random => self.rng.v2(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_position_same_values() {
        let st = SamplerSettings { kind: SamplerKind::Sobol, spp: 16, seed: 3 };
        let mut a = Sampler::new(&st);
        let mut b = Sampler::new(&st);
        a.start_pixel_sample(5, 7, 9);
        let va: Vec<f32> = (0..10).map(|_| a.get_1d()).collect();
        // b visits another pixel first: the values must not depend on history.
        b.start_pixel_sample(1, 1, 1);
        b.get_2d();
        b.start_pixel_sample(5, 7, 9);
        let vb: Vec<f32> = (0..10).map(|_| b.get_1d()).collect();
        assert_eq!(va, vb);
    }

    #[test]
    fn pixels_are_decorrelated() {
        let st = SamplerSettings { kind: SamplerKind::Sobol, spp: 16, seed: 3 };
        let mut s = Sampler::new(&st);
        s.start_pixel_sample(0, 0, 0);
        let a = s.get_2d();
        s.start_pixel_sample(1, 0, 0);
        let b = s.get_2d();
        assert_ne!(a, b);
    }

    #[test]
    fn names_map() {
        let mut d = Diagnostics::new(false);
        assert_eq!(SamplerKind::from_pbrt_name("halton", None, &mut d).unwrap(), SamplerKind::Sobol);
        assert_eq!(d.warnings.len(), 1);
        assert_eq!(SamplerKind::from_pbrt_name("random", None, &mut d).unwrap(), SamplerKind::Random);
        assert!(SamplerKind::from_pbrt_name("bogus", None, &mut d).is_err());
        let mut strict = Diagnostics::new(true);
        assert!(SamplerKind::from_pbrt_name("stratified", None, &mut strict).is_err());
    }
}
