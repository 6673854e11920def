//! Passes: GPU stages recorded from kernels. Each records into a `Recorder`; none submits
//! inside a frame.
pub mod albedo;
pub mod color_reg;
pub mod deform;
pub mod deform_bwd;
pub mod deform_tri;
pub mod face;
pub mod laplacian;
pub mod loss;
pub mod lpips;
pub mod lpips_weights;
pub mod part_mask;
pub mod render;
pub mod render_bwd;
pub mod seam;
pub mod skin;
pub mod sort;
