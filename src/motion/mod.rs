//! Motion data. For now only the built-in synthetic gait set; the BVH pipeline and the paper's
//! representation land here with the motion-data issue.
pub mod synth;
