//! posedb: skeleton-agnostic pose similarity for motion capture.

pub mod bvh;
pub mod kinematics;
pub mod skeleton;
