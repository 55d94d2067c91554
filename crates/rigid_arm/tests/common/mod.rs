//! What the rigid model's tests share: a small deterministic generator (xorshift64*), so
//! that the tests need no dependency and every run draws the same states.

use rigid_arm::JointVector;

pub struct Rng(pub u64);

impl Rng {
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let bits = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11;
        lo + (hi - lo) * (bits as f64 / (1u64 << 53) as f64)
    }

    pub fn joints(&mut self, scale: f64) -> JointVector {
        JointVector::from_fn(|_, _| self.uniform(-scale, scale))
    }
}
