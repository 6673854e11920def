//! Render inputs: the camera, the filters, and a set of isotropic Gaussians on the CPU, with
//! the checks that turn bad values into errors that name the key.
use crate::math::{DMat3, DVec3};
use crate::{Error, Result};
use persona_kernels::cpu::View;
use persona_kernels::consts::MAX_CHANNELS;

/// The largest sigma a scene may hold.
pub const MAX_SIGMA: f32 = 1e6;

/// Pinhole camera, OpenCV axes, world to camera `x_cam = R x + t`.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    pub rot: [[f64; 3]; 3],
    pub trans: [f64; 3],
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: u32,
    pub height: u32,
}

/// Filters and compositing of a render.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    /// px^2 added to each projected covariance: 0.1 is Mip-Splatting (PERSONA), 0.3 classic 3DGS.
    pub filter2d: f64,
    /// Mip-Splatting's opacity compensation for the 2D filter (off for classic 3DGS).
    pub compensation: bool,
    /// World-space variance of the Mip-Splatting 3D filter, 0.2 (d/f)^2; 0 turns it off.
    pub filter3d: f64,
    /// One value per feature channel.
    pub background: Vec<f32>,
}

impl RenderSettings {
    /// PERSONA's settings: Mip-Splatting 2D filter 0.1 with compensation, no 3D filter.
    pub fn persona(channels: usize) -> Self {
        RenderSettings { filter2d: 0.1, compensation: true, filter3d: 0.0, background: vec![0.0; channels] }
    }
}

/// The near plane (conventions.md).
pub const NEAR: f64 = 0.01;
/// Largest image edge the engine accepts.
pub const MAX_IMAGE_EDGE: u32 = 16384;

impl Camera {
    /// A camera at `centre` (world) looking along `forward`, image y along `down`: OpenCV axes
    /// with rows right, down, forward.
    fn looking(width: u32, height: u32, f: f64, centre: DVec3, forward: DVec3, down: DVec3) -> Camera {
        let fwd = forward.normalize();
        let right = down.cross(fwd).normalize();
        let down = fwd.cross(right);
        let rot = DMat3::from_cols(right, down, fwd).transpose();
        let trans = -(rot * centre);
        let rows = [rot.row(0).to_array(), rot.row(1).to_array(), rot.row(2).to_array()];
        Camera { rot: rows, trans: trans.to_array(), fx: f, fy: f, cx: width as f64 / 2.0, cy: height as f64 / 2.0, width, height }
    }

    /// A front camera whose image a 1.72 m body standing at the origin (world y up) fills to
    /// about 90% of the height.
    pub fn framing(width: u32, height: u32) -> Camera {
        let f = 1.2 * height as f64;
        let dist = f * 1.72 / (0.9 * height as f64);
        Self::looking(width, height, f, DVec3::new(0.0, 0.86, dist), DVec3::NEG_Z, DVec3::NEG_Y)
    }

    /// A camera of focal length `f` px on a circle about the standing body's vertical axis
    /// (`angle` radians from the front), far enough for the body to fill about 90% of the height.
    pub fn orbit_focal(width: u32, height: u32, angle: f64, f: f64) -> Camera {
        let dist = f * 1.72 / (0.9 * height as f64);
        let (s, c) = angle.sin_cos();
        let centre = DVec3::new(dist * s, 0.86, dist * c);
        Self::looking(width, height, f, centre, DVec3::new(-centre.x, 0.0, -centre.z), DVec3::NEG_Y)
    }

    /// `framing` turned by `angle` radians about the body's vertical axis, looking at it.
    pub fn orbit(width: u32, height: u32, angle: f64) -> Camera {
        let front = Self::framing(width, height);
        let dist = front.trans[2];
        let (s, c) = angle.sin_cos();
        let centre = DVec3::new(dist * s, 0.86, dist * c);
        let mut cam = Self::looking(width, height, front.fx, centre, DVec3::new(-centre.x, 0.0, -centre.z), DVec3::NEG_Y);
        cam.fy = front.fy;
        cam
    }

    /// The camera of a 2D image fit: identity pose, focal length the image's larger side.
    pub fn fit(width: u32, height: u32) -> Camera {
        let f = width.max(height) as f64;
        Self::looking(width, height, f, DVec3::ZERO, DVec3::Z, DVec3::Y)
    }

    /// The world-to-camera rotation as 9 values, row by row (what kernels and the C ABI take).
    pub fn rotation_row_major(&self) -> [f64; 9] {
        let r = self.rot;
        [r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2]]
    }

    pub fn view(&self, s: &RenderSettings) -> View {
        View {
            rot: self.rot,
            trans: self.trans,
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            width: self.width,
            height: self.height,
            filter2d: s.filter2d,
            compensation: s.compensation,
            filter3d: s.filter3d,
            near: NEAR,
        }
    }

    /// Checks the camera; `file` names where it came from in errors.
    pub fn validate(&self, file: &str) -> Result<()> {
        for (key, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::input(file, key, format!("expected a finite focal length > 0, found {v}")));
            }
        }
        for (key, v) in [("cx", self.cx), ("cy", self.cy)] {
            if !v.is_finite() {
                return Err(Error::input(file, key, format!("expected a finite value, found {v}")));
            }
        }
        for (key, v) in [("width", self.width), ("height", self.height)] {
            if v == 0 || v > MAX_IMAGE_EDGE {
                return Err(Error::input(file, key, format!("expected 1..={MAX_IMAGE_EDGE} pixels, found {v}")));
            }
        }
        if self.rot.iter().flatten().any(|v| !v.is_finite()) {
            return Err(Error::input(file, "R", "expected finite values"));
        }
        if self.trans.iter().any(|v| !v.is_finite()) {
            return Err(Error::input(file, "t", "expected finite values"));
        }
        // R R^T = I and det R = +1, to float32 precision.
        let r = &self.rot;
        let mut worst = 0.0f64;
        for i in 0..3 {
            for j in 0..3 {
                let dot: f64 = (0..3).map(|k| r[i][k] * r[j][k]).sum();
                worst = worst.max((dot - if i == j { 1.0 } else { 0.0 }).abs());
            }
        }
        let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1]) - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
            + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
        if worst > 1e-4 || (det - 1.0).abs() > 1e-4 {
            return Err(Error::input(
                file,
                "R",
                format!("expected a rotation (orthonormal, determinant 1); R R^T is off identity by {worst:.3e}, det R = {det:.6}"),
            ));
        }
        Ok(())
    }
}

impl RenderSettings {
    pub fn validate(&self, file: &str, channels: usize) -> Result<()> {
        if !(self.filter2d.is_finite() && self.filter2d >= 0.0) {
            return Err(Error::input(file, "filter2d", format!("expected a finite variance >= 0, found {}", self.filter2d)));
        }
        if !(self.filter3d.is_finite() && self.filter3d >= 0.0) {
            return Err(Error::input(file, "filter3d", format!("expected a finite variance >= 0, found {}", self.filter3d)));
        }
        if self.background.len() != channels {
            return Err(Error::input(file, "background", format!("expected {channels} values (one per channel), found {}", self.background.len())));
        }
        if let Some(v) = self.background.iter().find(|v| !v.is_finite()) {
            return Err(Error::input(file, "background", format!("expected finite values, found {v}")));
        }
        Ok(())
    }
}

/// Isotropic Gaussians on the CPU.
#[derive(Clone, Debug, Default)]
pub struct Gaussians {
    /// [N,3] world-space centres
    pub means: Vec<f32>,
    /// [N] standard deviations (world units, > 0)
    pub sigmas: Vec<f32>,
    /// [N] opacities in [0, 1]
    pub opacities: Vec<f32>,
    /// [N,C] feature channels (RGB is 3 of them)
    pub features: Vec<f32>,
    pub channels: usize,
}

impl Gaussians {
    pub fn len(&self) -> usize {
        self.sigmas.len()
    }
    pub fn is_empty(&self) -> bool {
        self.sigmas.is_empty()
    }

    /// Checks shapes and values; `features_key` names the feature array in errors.
    pub fn validate(&self, file: &str, features_key: &str) -> Result<()> {
        let n = self.sigmas.len();
        if self.channels == 0 || self.channels > MAX_CHANNELS as usize {
            return Err(Error::input(file, features_key, format!("expected 1..={MAX_CHANNELS} channels, found {}", self.channels)));
        }
        if n > u32::MAX as usize / 4 {
            return Err(Error::input(file, "sigmas", format!("{n} Gaussians is more than the engine's limit")));
        }
        let shapes = [("means", self.means.len(), 3 * n, "[N,3]"), ("opacities", self.opacities.len(), n, "[N]"), (features_key, self.features.len(), self.channels * n, "[N,C]")];
        for (key, got, want, shape) in shapes {
            if got != want {
                return Err(Error::input(file, key, format!("expected {shape} with N = {n} (sigmas), found {got} values")));
            }
        }
        let bad = |v: &[f32]| v.iter().filter(|x| !x.is_finite()).count();
        for (key, v) in [("means", &self.means), ("sigmas", &self.sigmas), ("opacities", &self.opacities), (features_key, &self.features)] {
            let b = bad(v);
            if b > 0 {
                return Err(Error::input(file, key, format!("expected finite values, found {b} NaN or infinite")));
            }
        }
        if let Some((i, s)) = self.sigmas.iter().enumerate().find(|(_, s)| **s <= 0.0) {
            return Err(Error::input(file, "sigmas", format!("expected sigma > 0, found {s} at index {i}")));
        }
        // Beyond this the projected covariance's f32 determinant overflows and the Gaussian
        // would vanish without a word.
        if let Some((i, s)) = self.sigmas.iter().enumerate().find(|(_, s)| **s > MAX_SIGMA) {
            return Err(Error::input(file, "sigmas", format!("expected sigma <= {MAX_SIGMA:e} (in scene units), found {s} at index {i}")));
        }
        if let Some((i, o)) = self.opacities.iter().enumerate().find(|(_, o)| !(0.0..=1.0).contains(*o)) {
            return Err(Error::input(file, "opacities", format!("expected opacities in [0, 1], found {o} at index {i}")));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::Camera;

    #[test]
    fn camera_builders_give_opencv_frames() {
        let f = Camera::framing(64, 48);
        assert_eq!(f.rot, [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]);
        assert!((f.trans[1] - 0.86).abs() < 1e-12 && f.trans[2] > 0.0, "{:?}", f.trans);
        let o = Camera::orbit(64, 48, 0.0);
        for i in 0..3 {
            for j in 0..3 {
                assert!((o.rot[i][j] - f.rot[i][j]).abs() < 1e-12);
            }
            assert!((o.trans[i] - f.trans[i]).abs() < 1e-12);
        }
        // A quarter turn puts the camera on +x, looking back at the body's axis.
        let q = Camera::orbit(64, 48, std::f64::consts::FRAC_PI_2);
        assert!((q.rot[2][0] + 1.0).abs() < 1e-12, "forward is -x: {:?}", q.rot[2]);
        let fit = Camera::fit(40, 30);
        assert_eq!((fit.rot, fit.trans, fit.fx, fit.cx, fit.cy), ([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], [0.0; 3], 40.0, 20.0, 15.0));
    }
}
