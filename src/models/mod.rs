//! The paper's networks, each written once over any backend, and the bundle inference loads.
pub mod bundle;
pub mod classifier;
pub mod contact_net;
pub mod foot_slip;
pub mod generator;
pub mod manifold;
pub use contact_net::{ContactInput, ContactNet, ContactNetConfig, HipUnits};
