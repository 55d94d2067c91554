//! A small, portable pseudo-random number generator so that training is
//! reproducible bit for bit on any machine and with any toolchain.
//!
//! The generator is xoshiro256** (Blackman and Vigna, "Scrambled linear
//! pseudorandom number generators", ACM TOMS 2021), seeded from one `u64`
//! through SplitMix64 as its authors recommend. Both use only wrapping integer
//! arithmetic, shifts and rotations, whose results Rust defines exactly on every
//! platform. Floating-point draws are built from the top 53 bits by an exact
//! integer-to-float conversion and a multiplication by a power of two, so they
//! are exact as well.
//!
//! It is not cryptographically secure; it only has to be well distributed and
//! deterministic.

/// One step of SplitMix64 (Steele, Lea and Flood, OOPSLA 2014): advances
/// `state` by the golden-ratio increment and returns a well-mixed output.
///
/// Used to expand a single seed into xoshiro256**'s four words, because seeding
/// xoshiro directly with small integers would start it in a poorly mixed state.
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The xoshiro256** generator (period 2^256 − 1).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Xoshiro256StarStar {
    state: [u64; 4],
}

impl Xoshiro256StarStar {
    /// Seeds the generator from one `u64` through [`splitmix64`].
    ///
    /// SplitMix64 is a bijection of its 64-bit state onto outputs, so the four
    /// words can never all be zero (the one state xoshiro must avoid).
    pub fn from_seed(seed: u64) -> Self {
        let mut splitmix_state = seed;
        let state = [
            splitmix64(&mut splitmix_state),
            splitmix64(&mut splitmix_state),
            splitmix64(&mut splitmix_state),
            splitmix64(&mut splitmix_state),
        ];
        Self { state }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let result = self.state[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let shifted = self.state[1] << 17;
        self.state[2] ^= self.state[0];
        self.state[3] ^= self.state[1];
        self.state[1] ^= self.state[2];
        self.state[0] ^= self.state[3];
        self.state[2] ^= shifted;
        self.state[3] = self.state[3].rotate_left(45);
        result
    }

    /// A uniform draw from `[0, 1)` on the grid of multiples of 2^-53.
    pub fn next_f64(&mut self) -> f64 {
        // The upper bits of xoshiro256** are its best ones; 53 of them fill an
        // f64 mantissa exactly, so the conversion and the scaling are exact.
        const TWO_POW_MINUS_53: f64 = 1.0 / (1u64 << 53) as f64;
        (self.next_u64() >> 11) as f64 * TWO_POW_MINUS_53
    }

    /// A uniform draw from `[low, high)`.
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.next_f64()
    }

    /// A uniform integer in `0..bound`, without modulo bias; `0` if `bound` is 0.
    pub fn below(&mut self, bound: usize) -> usize {
        if bound <= 1 {
            return 0;
        }
        let bound = bound as u64;
        // Rejecting the incomplete last block of 2^64 mod bound values makes every
        // residue equally likely; fewer than half the draws are ever rejected.
        let rejection_limit = u64::MAX - (u64::MAX % bound);
        loop {
            let draw = self.next_u64();
            if draw < rejection_limit {
                // `draw % bound < bound`, which came from a usize.
                return (draw % bound) as usize;
            }
        }
    }

    /// Fisher-Yates shuffle of `items` in place.
    pub fn shuffle<T>(&mut self, items: &mut [T]) {
        for last in (1..items.len()).rev() {
            let chosen = self.below(last + 1);
            items.swap(last, chosen);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix64_matches_reference_outputs() {
        // First outputs of Vigna's reference splitmix64.c for seed 1234567
        // (reproduced with an independent Python transcription of that C).
        let mut state = 1_234_567u64;
        let expected = [
            6_457_827_717_110_365_317u64,
            3_203_168_211_198_807_973,
            9_817_491_932_198_370_423,
            4_593_380_528_125_082_431,
            16_408_922_859_458_223_821,
        ];
        for value in expected {
            assert_eq!(splitmix64(&mut state), value);
        }
    }

    #[test]
    fn xoshiro_matches_reference_outputs() {
        // Vigna's reference xoshiro256starstar.c started from the state
        // {1, 2, 3, 4} (the first value, rotl(2 * 5, 7) * 9 = 11520, by hand).
        let mut generator = Xoshiro256StarStar {
            state: [1, 2, 3, 4],
        };
        let expected = [
            11_520u64,
            0,
            1_509_978_240,
            1_215_971_899_390_074_240,
            1_216_172_134_540_287_360,
            607_988_272_756_665_600,
        ];
        for value in expected {
            assert_eq!(generator.next_u64(), value);
        }
    }

    #[test]
    fn unit_draws_stay_in_range_and_have_mean_one_half() {
        let mut generator = Xoshiro256StarStar::from_seed(7);
        let count = 100_000;
        let mut sum = 0.0;
        for _ in 0..count {
            let draw = generator.next_f64();
            assert!((0.0..1.0).contains(&draw));
            sum += draw;
        }
        let mean = sum / f64::from(count);
        // Standard error of the mean is 1/sqrt(12 n) ~ 9e-4; allow 5 of them.
        assert!((mean - 0.5).abs() < 5e-3, "mean {mean}");
    }

    #[test]
    fn below_covers_every_value_and_shuffle_is_a_permutation() {
        let mut generator = Xoshiro256StarStar::from_seed(3);
        let mut seen = [0usize; 7];
        for _ in 0..7_000 {
            seen[generator.below(7)] += 1;
        }
        assert!(seen.iter().all(|&hits| hits > 800), "{seen:?}");

        let mut items: Vec<usize> = (0..50).collect();
        generator.shuffle(&mut items);
        let mut sorted = items.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..50).collect::<Vec<_>>());
        assert_ne!(items, sorted);
    }
}
