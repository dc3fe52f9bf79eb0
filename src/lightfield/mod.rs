//! Spherical light fields: the view layout, the bake of a model into every view, and the
//! on-disk cache of bakes.

pub mod views;

pub use views::{ViewLayout, ViewWeights};
