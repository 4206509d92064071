//! The paper's networks, each written once over any backend.
pub mod classifier;
pub mod contact_net;
pub mod generator;
pub mod manifold;
pub use contact_net::{ContactInput, ContactNet, ContactNetConfig, HipUnits};
