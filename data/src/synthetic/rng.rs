//! The random numbers of one scene: a ChaCha8 stream keyed by (seed, split, index, attempt), and
//! the few distributions the generator draws from. Only integer operations of the stream and
//! IEEE arithmetic (with `libm` for logarithms and cosines) are used, so a key gives the same
//! numbers on every platform and with every version of `rand` that keeps ChaCha8 as it is.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{RngCore, SeedableRng};

/// Domain tag in the first bytes of every key, so that these streams never coincide with other
/// uses of ChaCha8 seeded from small integers.
const KEY_TAG: [u8; 4] = *b"STSY";

/// A deterministic random stream for one generation attempt of one scene.
pub(crate) struct SceneRng(ChaCha8Rng);

impl SceneRng {
    /// The stream of attempt `attempt` of scene `index` of split `split_code` under `seed`.
    /// Distinct keys give independent streams (ChaCha8 keyed by 256 bits).
    pub fn new(seed: u64, split_code: u32, index: u64, attempt: u32) -> Self {
        let mut key = [0u8; 32];
        key[0..4].copy_from_slice(&KEY_TAG);
        key[4..8].copy_from_slice(&split_code.to_le_bytes());
        key[8..16].copy_from_slice(&seed.to_le_bytes());
        key[16..24].copy_from_slice(&index.to_le_bytes());
        key[24..28].copy_from_slice(&attempt.to_le_bytes());
        SceneRng(ChaCha8Rng::from_seed(key))
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn unit(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }

    /// Normal with mean and standard deviation (Box–Muller).
    pub fn normal(&mut self, mean: f64, sd: f64) -> f64 {
        let u1 = 1.0 - self.unit(); // (0, 1]
        let u2 = self.unit();
        let r = (-2.0 * libm::log(u1)).sqrt();
        mean + sd * r * libm::cos(2.0 * std::f64::consts::PI * u2)
    }

    /// Normal clamped to [lo, hi].
    pub fn normal_in(&mut self, mean: f64, sd: f64, lo: f64, hi: f64) -> f64 {
        self.normal(mean, sd).clamp(lo, hi)
    }

    /// Index drawn with probability proportional to `weights` (which must not all be zero).
    pub fn weighted(&mut self, weights: &[f64]) -> usize {
        let total: f64 = weights.iter().sum();
        let mut x = self.unit() * total;
        for (i, w) in weights.iter().enumerate() {
            if x < *w {
                return i;
            }
            x -= w;
        }
        weights.len() - 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_key_same_stream_other_key_other_stream() {
        let a: Vec<u64> = {
            let mut r = SceneRng::new(7, 1, 3, 0);
            (0..8).map(|_| r.0.next_u64()).collect()
        };
        let b: Vec<u64> = {
            let mut r = SceneRng::new(7, 1, 3, 0);
            (0..8).map(|_| r.0.next_u64()).collect()
        };
        assert_eq!(a, b);
        for (seed, split, index, attempt) in [(8, 1, 3, 0), (7, 2, 3, 0), (7, 1, 4, 0), (7, 1, 3, 1)] {
            let mut r = SceneRng::new(seed, split, index, attempt);
            let c: Vec<u64> = (0..8).map(|_| r.0.next_u64()).collect();
            assert_ne!(a, c);
        }
    }

    #[test]
    fn stream_is_pinned() {
        // Guards the key layout and the ChaCha8 stream: if either changes, every scene changes
        // (and GENERATOR_VERSION must be bumped with the golden hashes of the integration tests).
        assert_eq!(SceneRng::new(0, 3, 0, 0).0.next_u64(), 0x0e57_540f_73b3_1f5b);
        assert_eq!(SceneRng::new(1, 1, 1, 1).unit(), 0.6756892262177219);
    }

    #[test]
    fn distributions_stay_in_range() {
        let mut r = SceneRng::new(1, 1, 1, 0);
        for _ in 0..1000 {
            let u = r.uniform(2.0, 3.0);
            assert!((2.0..3.0).contains(&u));
            let n = r.normal_in(0.0, 1.0, -2.0, 2.0);
            assert!((-2.0..=2.0).contains(&n));
            assert!(r.weighted(&[0.0, 1.0, 0.0]) == 1);
        }
        let mean: f64 = (0..4000).map(|_| r.normal(1.0, 2.0)).sum::<f64>() / 4000.0;
        assert!((mean - 1.0).abs() < 0.15, "mean {mean}");
    }
}
