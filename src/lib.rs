//! posedb: skeleton-agnostic pose similarity for motion capture.

pub mod align;
pub mod bvh;
pub mod cli;
pub mod clip;
pub mod db;
pub mod descriptor;
pub mod index;
pub mod ingest;
pub mod kinematics;
pub mod query;
pub mod skeleton;
pub mod store;
pub mod variants;
