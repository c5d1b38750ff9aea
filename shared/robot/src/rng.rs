//! A tiny deterministic PRNG (SplitMix64) for IK seeds and sampling.

/// SplitMix64: fast, deterministic, good enough for seeds and sampling.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator with the given seed.
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

impl crate::RobotModel {
    /// A uniformly random configuration within the limits (continuous
    /// joints in `[−π, π)`).
    pub fn random_config(&self, rng: &mut SplitMix64) -> Vec<f64> {
        (0..self.dof())
            .map(|i| {
                let lo = self.lower[i].max(-std::f64::consts::PI);
                let hi = self.upper[i].min(std::f64::consts::PI);
                rng.uniform(lo, hi)
            })
            .collect()
    }
}
