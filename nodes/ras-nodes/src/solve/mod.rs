//! Pose solvers: robust Umeyama (the method) and ICP (its ablation).
pub mod icp;
pub mod umeyama;
