//! Dynamic loss scaling, for training whose matmuls round their operands to f16
//! (`GPU_STYLE_F16=matmul`): the loss's gradient is multiplied by S before the backward pass, so
//! that small gradients stay above f16's smallest normal number (6.1e-5) when a backward matmul
//! rounds them, and AdamW reads each gradient times 1/S into its f32 moments and f32 master
//! weights. A step whose gradients overflowed (a non-finite global norm) is skipped and S
//! halved; after [`LossScale::GROWTH_INTERVAL`] good steps in a row S doubles. These are
//! PyTorch's `GradScaler` defaults.

/// The scale of one training run: off (S = 1, no check, no readback) or dynamic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LossScale {
    /// S: what the backward pass's seed is multiplied by
    pub scale: f32,
    dynamic: bool,
    good_steps: u32,
    /// steps skipped so far for an overflow
    pub skipped: u64,
}

impl LossScale {
    /// The first S of a dynamic scale: 2^16.
    pub const INITIAL: f32 = 65536.0;
    /// Good steps in a row after which S doubles.
    pub const GROWTH_INTERVAL: u32 = 2000;
    /// S never falls below this; a run whose gradients overflow even at S = 1 stops instead.
    pub const MIN: f32 = 1.0;

    /// S = 1 and no overflow check: plain f32 training.
    pub fn off() -> Self {
        LossScale { scale: 1.0, dynamic: false, good_steps: 0, skipped: 0 }
    }

    /// Dynamic scaling from [`Self::INITIAL`].
    pub fn dynamic() -> Self {
        LossScale { scale: Self::INITIAL, dynamic: true, good_steps: 0, skipped: 0 }
    }

    pub fn is_dynamic(&self) -> bool {
        self.dynamic
    }

    /// After a step with global gradient norm `norm` (of the scaled gradients): whether the
    /// step may be applied. A non-finite norm skips it and halves S; a finite one counts towards
    /// doubling S. Returns None where S cannot be lowered further (the gradients overflow
    /// unscaled: the run has diverged).
    pub fn update(&mut self, norm: f32) -> Option<bool> {
        if !self.dynamic {
            return Some(true);
        }
        if !norm.is_finite() {
            if self.scale <= Self::MIN {
                return None;
            }
            self.scale = (self.scale * 0.5).max(Self::MIN);
            self.good_steps = 0;
            self.skipped += 1;
            return Some(false);
        }
        self.good_steps += 1;
        if self.good_steps >= Self::GROWTH_INTERVAL {
            self.scale *= 2.0;
            self.good_steps = 0;
        }
        Some(true)
    }
}
