//! Built-in environments (for tests, examples and `aerodash train` before the quadrotor task).
pub mod pointmass;
pub use pointmass::{PointMassConfig, PointMassEnv};
