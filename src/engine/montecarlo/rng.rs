//! The Monte Carlo's seedable, platform-independent random numbers:
//! xoshiro256++ and SplitMix64 from `rand_xoshiro` (the rust-random
//! project's implementations of Vigna and Blackman's generators), with the
//! uniform and Box–Muller normal draws written here.
//!
//! Integer arithmetic only up to the uniform draw, so every platform gives
//! the same bits; the normal draw uses `ln`, `sqrt`, `sin` and `cos` from the
//! platform's libm, which is fixed on one build target.
//!
//! Why the normals are not `rand_distr`'s: its `StandardNormal` is a
//! ziggurat, which would give every set seed different cases from the ones
//! chango has drawn so far. A stored Monte Carlo set records only its seed,
//! and the service resumes unfinished sets chunk by chunk, possibly on a newer
//! binary: a set must draw the same cases for the same (seed, index) across
//! releases, so the Box–Muller transform on top of the crate's bits stays.
//!
//! Streams: [`Rng::for_case`] derives an independent generator from
//! (set seed, case index, stream id) alone, so a case never depends on the
//! order, thread or replica that ran it, and switching one dispersion off
//! (not drawing its stream) leaves every other dispersion's draw unchanged.

use rand_core::{Rng as _, SeedableRng};
use rand_xoshiro::{SplitMix64, Xoshiro256PlusPlus};

/// The first SplitMix64 output from `seed`: the mixing step of the stream
/// derivation.
fn splitmix64(seed: u64) -> u64 {
    SplitMix64::seed_from_u64(seed).next_u64()
}

/// xoshiro256++ with a cached second Box–Muller normal.
#[derive(Debug, Clone, PartialEq)]
pub struct Rng {
    gen: Xoshiro256PlusPlus,
    spare_normal: Option<f64>,
}

impl Rng {
    /// A generator whose state is four SplitMix64 outputs from `seed`
    /// (`rand_xoshiro`'s `seed_from_u64`).
    pub fn from_seed(seed: u64) -> Rng {
        Rng {
            gen: Xoshiro256PlusPlus::seed_from_u64(seed),
            spare_normal: None,
        }
    }

    /// The generator of stream `stream` of case `index` in the set seeded
    /// `set_seed`: the three are mixed through SplitMix64 in turn, so nearby
    /// indices give unrelated streams.
    pub fn for_case(set_seed: u64, index: u64, stream: u64) -> Rng {
        let a = splitmix64(set_seed);
        let b = splitmix64(a ^ index);
        Rng::from_seed(splitmix64(b ^ stream.wrapping_mul(0xD6E8_FEB8_6659_FD93)))
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.gen.next_u64()
    }

    /// Uniform on [0, 1) with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform on (0, 1]: safe for `ln`.
    fn uniform_open0(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A standard normal draw (Box–Muller; the pair's second value is kept
    /// for the next call).
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare_normal.take() {
            return z;
        }
        let u1 = self.uniform_open0();
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare_normal = Some(r * s);
        r * c
    }

    /// A normal draw with `mean` and `sd`, truncated to [lo, hi] by
    /// rejection (redrawn until inside; at most `MAX_REJECTIONS` tries,
    /// then the nearer bound, which for any sane range has probability
    /// below 1e-300). `sd = 0` returns `mean` (which the caller keeps
    /// inside the range).
    pub fn truncated_normal(&mut self, mean: f64, sd: f64, lo: f64, hi: f64) -> f64 {
        const MAX_REJECTIONS: u32 = 1000;
        if sd == 0.0 {
            return mean;
        }
        for _ in 0..MAX_REJECTIONS {
            let x = mean + sd * self.normal();
            if (lo..=hi).contains(&x) {
                return x;
            }
        }
        if (mean - lo).abs() < (hi - mean).abs() {
            lo
        } else {
            hi
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SplitMix64's published reference output for seed 1234567
    /// (the first five values of the reference C implementation).
    #[test]
    fn splitmix64_reference_values() {
        let mut sm = SplitMix64::seed_from_u64(1234567);
        let got: Vec<u64> = (0..5).map(|_| sm.next_u64()).collect();
        assert_eq!(
            got,
            vec![
                6457827717110365317,
                3203168211198807973,
                9817491932198370423,
                4593380528125082431,
                16408922859458223821
            ]
        );
    }

    /// xoshiro256++ written from its published definition (Blackman and
    /// Vigna, "Scrambled linear pseudorandom number generators", 2021): the
    /// crate's stream must be this one, bit for bit, or every stored set's
    /// cases would change.
    #[test]
    fn crate_generator_is_the_published_xoshiro256plusplus() {
        let mut sm = SplitMix64::seed_from_u64(99);
        let mut s = [0u64; 4];
        for w in &mut s {
            *w = sm.next_u64();
        }
        let mut r = Rng::from_seed(99);
        for _ in 0..1000 {
            let [s0, s1, s2, s3] = s;
            let expected = s0.wrapping_add(s3).rotate_left(23).wrapping_add(s0);
            let t = s1 << 17;
            let mut n = [s0, s1, s2 ^ s0, s3 ^ s1];
            n[1] ^= n[2];
            n[0] ^= n[3];
            n[2] ^= t;
            n[3] = n[3].rotate_left(45);
            s = n;
            assert_eq!(r.next_u64(), expected);
        }
    }

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = {
            let mut r = Rng::for_case(42, 7, 1);
            (0..4).map(|_| r.next_u64()).collect()
        };
        let b: Vec<u64> = {
            let mut r = Rng::for_case(42, 7, 1);
            (0..4).map(|_| r.next_u64()).collect()
        };
        assert_eq!(a, b);
        for (seed, index, stream) in [(43, 7, 1), (42, 8, 1), (42, 7, 2)] {
            let mut r = Rng::for_case(seed, index, stream);
            let c: Vec<u64> = (0..4).map(|_| r.next_u64()).collect();
            assert_ne!(a, c, "({seed}, {index}, {stream})");
        }
    }

    /// Moments of 200 000 normals: mean within 5 standard errors of 0
    /// (5/sqrt(n) = 0.011), variance within 5 of its standard errors of 1
    /// (5 sqrt(2/n) = 0.016), and the fraction beyond 2 sigma within 5
    /// binomial standard errors of 4.55 %.
    #[test]
    fn normal_moments() {
        let n = 200_000;
        let mut r = Rng::for_case(1, 2, 3);
        let xs: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        let tail = xs.iter().filter(|x| x.abs() > 2.0).count() as f64 / n as f64;
        assert!(mean.abs() < 5.0 / (n as f64).sqrt(), "mean {mean}");
        assert!(
            (var - 1.0).abs() < 5.0 * (2.0 / n as f64).sqrt(),
            "var {var}"
        );
        let p = 0.045_500_263_896;
        assert!(
            (tail - p).abs() < 5.0 * (p * (1.0 - p) / n as f64).sqrt(),
            "tail {tail}"
        );
        let u: Vec<f64> = (0..n).map(|_| r.uniform()).collect();
        assert!(u.iter().all(|x| (0.0..1.0).contains(x)));
        let um = u.iter().sum::<f64>() / n as f64;
        assert!(
            (um - 0.5).abs() < 5.0 * (1.0 / 12.0 / n as f64).sqrt(),
            "uniform mean {um}"
        );
    }

    #[test]
    fn truncated_normal_stays_inside() {
        let mut r = Rng::for_case(9, 9, 9);
        for _ in 0..10_000 {
            let x = r.truncated_normal(88.0, 5.0, 40.0, 90.0);
            assert!((40.0..=90.0).contains(&x));
        }
        assert_eq!(
            r.truncated_normal(60.0, 0.0, 40.0, 90.0).to_bits(),
            60f64.to_bits()
        );
    }
}
