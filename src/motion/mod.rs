//! Motion data: BVH in and out, skeletons and roles, clips (FK, units, floor, resampling), the
//! paper's representation and its inverse, contacts, mirroring, datasets, and the built-in
//! synthetic gait set.
pub mod bvh;
pub mod clip;
pub mod contact;
pub mod dataset;
pub mod features;
pub mod foot_lock;
pub mod mirror;
pub mod retarget;
pub mod skeleton;
pub mod synth;
pub mod windows;
