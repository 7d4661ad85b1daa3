//! The project's one seeded random-number stream: ChaCha8 ([`rand_chacha`]), uniform draws
//! through [`rand`] (53 random bits per `f64`), normals by Box–Muller.
//!
//! Every seeded draw of the project goes through it — the synthetic generator
//! (`forewarn_tools::synth`), the sudden reach's onset (`forewarn_tools::synth::surprise`), `forewarn cell`'s
//! per-scenario seeds, the test fixtures and the geometry tests — so that a seed means the same
//! thing everywhere and the same seed gives the same numbers on every machine (ChaCha8 and
//! `rand`'s `f64` conversion are platform-independent; the normals use only `ln`, `sqrt` and
//! `sin_cos` of those draws). The fitter's factor starts (`forewarn_tools::fit`) use ChaCha8 directly.
//!
//! Not on the per-frame path: nothing in the sidecar draws random numbers.

use rand::{Rng as _, RngCore as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;

use crate::geom::Vec3;

/// A seeded ChaCha8 stream with a Box–Muller spare.
#[derive(Debug, Clone)]
pub struct Rng {
    inner: ChaCha8Rng,
    spare: Option<f64>,
}

impl Rng {
    /// The stream of `seed` (stream 0).
    pub fn new(seed: u64) -> Self {
        Self::with_stream(seed, 0)
    }

    /// Stream `stream` of `seed`: ChaCha's 64-bit stream id, so that e.g. person k of a
    /// synthetic recording draws from its own stream and does not depend on the others.
    pub fn with_stream(seed: u64, stream: u64) -> Self {
        let mut inner = ChaCha8Rng::seed_from_u64(seed);
        inner.set_stream(stream);
        Rng { inner, spare: None }
    }

    /// 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.inner.next_u64()
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        self.inner.random::<f64>()
    }

    /// Uniform in [a, b).
    pub fn uniform(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.unit()
    }

    /// Standard normal (Box–Muller; the second value of a pair is kept for the next call).
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let u1 = 1.0 - self.unit(); // (0, 1]
        let u2 = self.unit();
        let r = (-2.0 * u1.ln()).sqrt();
        let (sn, cs) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(r * sn);
        r * cs
    }

    /// A vector of three independent `N(0, sigma²)` coordinates.
    pub fn jitter(&mut self, sigma: f64) -> Vec3 {
        [sigma * self.normal(), sigma * self.normal(), sigma * self.normal()]
    }

    /// A point uniform in the cube [−s/2, s/2)³.
    pub fn cube(&mut self, s: f64) -> Vec3 {
        [(self.unit() - 0.5) * s, (self.unit() - 0.5) * s, (self.unit() - 0.5) * s]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_and_stream_give_the_same_numbers_and_streams_differ() {
        let (mut a, mut b, mut c) = (Rng::with_stream(7, 1), Rng::with_stream(7, 1), Rng::with_stream(7, 2));
        let xa: Vec<f64> = (0..8).map(|_| a.normal()).collect();
        let xb: Vec<f64> = (0..8).map(|_| b.normal()).collect();
        let xc: Vec<f64> = (0..8).map(|_| c.normal()).collect();
        assert_eq!(xa, xb);
        assert_ne!(xa, xc);
    }

    #[test]
    fn uniform_and_normal_draws_have_their_moments() {
        let mut r = Rng::new(3);
        let n = 20_000;
        let u: Vec<f64> = (0..n).map(|_| r.uniform(-1.0, 3.0)).collect();
        assert!(u.iter().all(|x| (-1.0..3.0).contains(x)));
        let mean = u.iter().sum::<f64>() / n as f64;
        assert!((mean - 1.0).abs() < 0.05, "uniform mean {mean}");
        let z: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let m = z.iter().sum::<f64>() / n as f64;
        let v = z.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n as f64;
        assert!(m.abs() < 0.03 && (v - 1.0).abs() < 0.05, "normal mean {m}, variance {v}");
    }
}
