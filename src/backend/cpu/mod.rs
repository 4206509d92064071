//! The plain-Rust CPU reference: straightforward loops, written for obviousness rather than
//! speed. Every GPU kernel is tested against it, and it is tested against finite differences.
mod activation;
mod attention;
mod conv1d;
mod elementwise;
mod graph;
mod kinematics;
mod layout;
mod loss;
mod matmul;
mod norm;
mod optim;
mod random;
mod reduce;
mod temporal;

use std::cell::{Ref, RefCell, RefMut};
use std::rc::Rc;

use super::{check_copy_range, TensorMeta, TensorOps};
use crate::error::{Error, Result};

pub use activation::activation_scalar;

#[derive(Clone, Debug)]
pub struct CpuTensor {
    data: Rc<RefCell<Vec<f32>>>,
    shape: Vec<usize>,
}

impl CpuTensor {
    fn new(data: Vec<f32>, shape: &[usize]) -> Self {
        CpuTensor { data: Rc::new(RefCell::new(data)), shape: shape.to_vec() }
    }
    pub(crate) fn read(&self) -> Ref<'_, Vec<f32>> {
        self.data.borrow()
    }
    pub(crate) fn write_guard(&self) -> RefMut<'_, Vec<f32>> {
        self.data.borrow_mut()
    }
}

impl TensorMeta for CpuTensor {
    fn shape(&self) -> &[usize] {
        &self.shape
    }
}

#[derive(Default, Debug, Clone)]
pub struct CpuBackend;

impl CpuBackend {
    pub fn new() -> Self {
        CpuBackend
    }
    pub(crate) fn tensor(&self, data: Vec<f32>, shape: &[usize]) -> CpuTensor {
        CpuTensor::new(data, shape)
    }
}

impl TensorOps for CpuBackend {
    type Tensor = CpuTensor;

    fn device_name(&self) -> String {
        "CPU reference".to_string()
    }

    fn from_slice(&self, data: &[f32], shape: &[usize]) -> Result<CpuTensor> {
        let n: usize = shape.iter().product();
        if n != data.len() {
            return Err(Error::shape(
                "from_slice",
                format!("{} values for shape {shape:?}", data.len()),
            ));
        }
        Ok(CpuTensor::new(data.to_vec(), shape))
    }

    fn zeros(&self, shape: &[usize]) -> Result<CpuTensor> {
        Ok(CpuTensor::new(vec![0.0; shape.iter().product()], shape))
    }

    fn fill(&self, t: &CpuTensor, value: f32) -> Result<()> {
        t.write_guard().iter_mut().for_each(|x| *x = value);
        Ok(())
    }

    fn write(&self, t: &CpuTensor, data: &[f32]) -> Result<()> {
        if data.len() != t.numel() {
            return Err(Error::shape(
                "write",
                format!("{} values for shape {:?}", data.len(), t.shape),
            ));
        }
        t.write_guard().copy_from_slice(data);
        Ok(())
    }

    fn copy_range(
        &self,
        src: &CpuTensor,
        src_start: usize,
        dst: &CpuTensor,
        dst_start: usize,
        len: usize,
    ) -> Result<()> {
        check_copy_range(src.numel(), src_start, dst.numel(), dst_start, len)?;
        // read out first: src and dst may be the same tensor
        let s = src.read()[src_start..src_start + len].to_vec();
        dst.write_guard()[dst_start..dst_start + len].copy_from_slice(&s);
        Ok(())
    }

    fn to_vec(&self, t: &CpuTensor) -> Result<Vec<f32>> {
        Ok(t.read().clone())
    }

    fn reshape(&self, t: &CpuTensor, shape: &[usize]) -> Result<CpuTensor> {
        if shape.iter().product::<usize>() != t.numel() {
            return Err(Error::shape("reshape", format!("{:?} to {shape:?}", t.shape)));
        }
        Ok(CpuTensor { data: t.data.clone(), shape: shape.to_vec() })
    }
}
