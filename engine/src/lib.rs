//! persona: a Vulkan compute engine that renders, animates and trains PERSONA Gaussian avatars.
pub mod animation;
pub mod avatar;
pub mod bench;
pub mod data;
pub mod body;
pub mod device;
pub mod error;
pub mod io;
pub mod math;
pub mod passes;
pub mod scene;
pub mod synth;
pub mod training;

pub use device::{Buffer, Device, DeviceOptions, Recorder, StageTimes};
pub use error::{Error, Result};
pub use passes::render::{Forward, FrameStats, GpuGaussians, Images, Renderer};
pub use persona_kernels as kernels;
pub use scene::{Camera, Gaussians, RenderSettings};
