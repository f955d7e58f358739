//! posedb: skeleton-agnostic pose similarity for motion capture.

pub mod align;
pub mod bvh;
pub mod cli;
pub mod clip;
pub mod descriptor;
pub mod kinematics;
pub mod skeleton;
pub mod variants;
