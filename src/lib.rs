//! sylva: real-time forest rendering for flight simulators.
//!
//! Data flows one way: a [`scenario::Scenario`] (RON, validated) becomes a [`scene::Scene`]
//! (loaded terrain, sun and camera paths), from which the [`render::Renderer`] draws frames
//! described by a [`render::FrameInput`], on a device the host owns.
#![warn(missing_docs)]

pub mod app;
pub mod bench;
pub mod budget;
pub mod camera;
pub mod gpu;
pub mod forest;
pub mod geo;
pub mod lighting;
pub mod lightfield;
pub mod reload;
pub mod render;
pub mod report;
pub mod scenario;
pub mod scene;
pub mod sun;
pub mod terrain;

pub use render::{FrameInput, RenderTargets, Renderer};
pub use scene::Scene;
