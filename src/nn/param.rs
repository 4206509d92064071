//! A named parameter with its gradient. The optimiser and the checkpoint walk the same list of
//! params, so a weight file's names are the layers' names.
use crate::backend::{Backend, TensorMeta};
use crate::error::Result;
use crate::rng::Rng;

pub struct Param<B: Backend> {
    pub name: String,
    pub value: B::Tensor,
    pub grad: B::Tensor,
    /// Set for the weights of a network that is only ever read (the frozen manifold and f_δ
    /// behind the generator): backward passes then skip this gradient's products (a linear
    /// layer's dW), which nothing would read.
    frozen: std::sync::atomic::AtomicBool,
}

impl<B: Backend> Param<B> {
    pub fn from_vec(
        be: &B,
        name: impl Into<String>,
        data: &[f32],
        shape: &[usize],
    ) -> Result<Self> {
        Ok(Param {
            name: name.into(),
            value: be.from_slice(data, shape)?,
            grad: be.zeros(shape)?,
            frozen: false.into(),
        })
    }

    /// Whether backward passes skip this parameter's gradient ([`ParamSet::freeze`]).
    pub fn is_frozen(&self) -> bool {
        self.frozen.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// PyTorch's default init for conv and linear layers: U(−1/√fan_in, 1/√fan_in).
    pub fn uniform_fan_in(
        be: &B,
        name: impl Into<String>,
        shape: &[usize],
        fan_in: usize,
        rng: &mut Rng,
    ) -> Result<Self> {
        let bound = 1.0 / (fan_in.max(1) as f32).sqrt();
        let data = rng.vec_uniform(shape.iter().product(), -bound, bound);
        Self::from_vec(be, name, &data, shape)
    }

    pub fn shape(&self) -> &[usize] {
        self.value.shape()
    }
}

/// Anything that owns parameters: layers and models. Visiting order is the checkpoint order.
pub trait ParamSet<B: Backend> {
    fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>));

    fn params(&self) -> Vec<&Param<B>> {
        let mut v = Vec::new();
        self.visit_params(&mut |p| v.push(p));
        v
    }

    /// Marks every parameter as frozen (or not): backward passes still return the input
    /// gradients but no longer add to these parameters' gradients, which stay as they are.
    fn freeze(&self, frozen: bool) {
        for p in self.params() {
            p.frozen.store(frozen, std::sync::atomic::Ordering::Relaxed);
        }
    }

    fn zero_grads(&self, be: &B) -> Result<()> {
        for p in self.params() {
            be.fill(&p.grad, 0.0)?;
        }
        Ok(())
    }

    fn num_params(&self) -> usize {
        self.params().iter().map(|p| p.value.numel()).sum()
    }
}
