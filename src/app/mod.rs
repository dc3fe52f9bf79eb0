//! sylva's own hosts of the renderer: offscreen targets, the headless flythrough, the live
//! scene with its file watcher, the headless watcher, the window viewer, and the bench.

pub mod bake;
pub mod bench;
pub mod fly;
pub mod free_camera;
pub mod headless;
pub mod live;
pub mod plan;
pub mod viewer;
pub mod viewer_panel;
mod viewer_session;
pub mod watch;
pub mod watcher;
pub mod window;
