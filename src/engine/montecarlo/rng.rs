//! A small, seedable, platform-independent random number generator for the
//! Monte Carlo (no dependency): SplitMix64 to expand seeds, xoshiro256++ as
//! the generator, Box–Muller normals.
//!
//! Both algorithms are public domain (Vigna and Blackman); they are written
//! here from their published definitions. Integer arithmetic only up to the
//! uniform draw, so every platform gives the same bits; the normal draw uses
//! `ln`, `sqrt`, `sin` and `cos` from the platform's libm, which is fixed on
//! one build target.
//!
//! Streams: [`Rng::for_case`] derives an independent generator from
//! (set seed, case index, stream id) alone, so a case never depends on the
//! order, thread or replica that ran it, and switching one dispersion off
//! (not drawing its stream) leaves every other dispersion's draw unchanged.

/// One SplitMix64 step: advance `state` and return the next output.
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// xoshiro256++ with a cached second Box–Muller normal.
#[derive(Debug, Clone, PartialEq)]
pub struct Rng {
    s: [u64; 4],
    spare_normal: Option<f64>,
}

impl Rng {
    /// A generator whose state is four SplitMix64 outputs from `seed`.
    pub fn from_seed(seed: u64) -> Rng {
        let mut sm = seed;
        let s = [
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
        ];
        // SplitMix64 never yields four zero words from one seed, but the
        // all-zero state is the one xoshiro forbids: guard it anyway.
        let s = if s == [0; 4] { [1, 0, 0, 0] } else { s };
        Rng {
            s,
            spare_normal: None,
        }
    }

    /// The generator of stream `stream` of case `index` in the set seeded
    /// `set_seed`: the three are mixed through SplitMix64 in turn, so nearby
    /// indices give unrelated streams.
    pub fn for_case(set_seed: u64, index: u64, stream: u64) -> Rng {
        let mut sm = set_seed;
        let a = splitmix64(&mut sm);
        let mut sm = a ^ index;
        let b = splitmix64(&mut sm);
        let mut sm = b ^ stream.wrapping_mul(0xD6E8_FEB8_6659_FD93);
        Rng::from_seed(splitmix64(&mut sm))
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let [s0, s1, s2, s3] = self.s;
        let result = s0.wrapping_add(s3).rotate_left(23).wrapping_add(s0);
        let t = s1 << 17;
        let mut s = [s0, s1, s2 ^ s0, s3 ^ s1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        self.s = s;
        result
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
        let mut s = 1234567u64;
        let got: Vec<u64> = (0..5).map(|_| splitmix64(&mut s)).collect();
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
