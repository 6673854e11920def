//! CPU twins of the kernels, in f64 where precision matters, written to read like the shaders.
//! They are the references the GPU tests compare against.
pub mod adam;
pub mod rotation;
pub mod seam;
pub mod deform;
pub mod color_reg;
pub mod features;
pub mod laplacian;
pub mod lbs;
pub mod loss;
pub mod mesh_mask;
pub mod lpips;
pub mod normals;
pub mod project;
pub mod rasterize;
pub mod render;
pub mod sort;
pub mod vec3;

/// Camera and filters in f64: what `FrameParams` holds in f32.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    /// World-to-camera rotation, rows.
    pub rot: [[f64; 3]; 3],
    pub trans: [f64; 3],
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: u32,
    pub height: u32,
    pub filter2d: f64,
    pub compensation: bool,
    pub filter3d: f64,
    pub near: f64,
}

impl View {
    pub fn tiles(&self) -> (u32, u32) {
        (self.width.div_ceil(crate::TILE), self.height.div_ceil(crate::TILE))
    }
}
