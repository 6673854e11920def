//! Skinning on the GPU: canonical means (plus offsets) to posed means through each Gaussian's
//! eight joint influences (`lbs_fwd`), and back to the canonical means and the joint
//! transforms (`lbs_bwd`, `lbs_bwd_transforms`).
use super::render::GpuGaussians;
use crate::avatar::Avatar;
use crate::body::kinematics::Rigid;
use crate::body::NUM_JOINTS;
use crate::device::{Buffer, Device, Recorder};
use crate::Result;
use persona_kernels::{self as k, LbsBwdPush, LbsBwdTransformsPush, LbsFwdPush};

/// An avatar's skinning data on the GPU, and the posed Gaussians it renders.
pub struct GpuAvatar {
    pub n: u32,
    /// [N,3] canonical means
    pub canonical: Buffer,
    /// [N,3] canonical offsets (the deformation network's output; zero without it)
    pub offsets: Buffer,
    /// [N,8] u32 and f32
    pub joints: Buffer,
    pub weights: Buffer,
    /// [55,12] per-frame joint transforms, written by the host before each frame
    pub transforms: Buffer,
    /// Posed Gaussians (means written by `lbs_fwd`).
    pub posed: GpuGaussians,
}

impl GpuAvatar {
    pub fn upload(dev: &Device, a: &Avatar) -> Result<GpuAvatar> {
        let n = a.n;
        let sigmas: Vec<f32> = a.log_scales.iter().map(|s| s.exp()).collect();
        Ok(GpuAvatar {
            n: n as u32,
            canonical: Buffer::from_slice(dev, "canonical_means", &a.canonical_means)?,
            offsets: Buffer::from_slice(dev, "canonical_offsets", &vec![0.0f32; 3 * n])?,
            joints: Buffer::from_slice(dev, "skin_joints", &a.skin_joints)?,
            weights: Buffer::from_slice(dev, "skin_weights", &a.skin_weights)?,
            transforms: Buffer::new(dev, "joint_transforms", (NUM_JOINTS * 12 * 4) as u64)?,
            posed: GpuGaussians {
                n: n as u32,
                channels: 3,
                means: Buffer::new(dev, "posed_means", n as u64 * 12)?,
                sigmas: Buffer::from_slice(dev, "sigmas", &sigmas)?,
                opacities: Buffer::from_slice(dev, "opacities", &vec![1.0f32; n])?,
                features: Buffer::from_slice(dev, "colors", &a.colors)?,
            },
        })
    }

    /// Writes the frame's joint transforms (host to GPU before recording; no readback).
    pub fn set_transforms(&self, dev: &Device, t: &[Rigid]) -> Result<()> {
        let flat: Vec<f32> = t.iter().flat_map(|r| r.to_3x4()).collect();
        self.transforms.write(dev, 0, bytemuck::cast_slice(&flat))
    }

    /// Records `lbs_fwd`: canonical means + offsets to `posed.means`.
    pub fn record_skin(&self, rec: &mut Recorder) -> Result<()> {
        rec.stage("lbs_fwd");
        let push = LbsFwdPush {
            means: self.canonical.address(),
            offsets: self.offsets.address(),
            joints: self.joints.address(),
            weights: self.weights.address(),
            transforms: self.transforms.address(),
            posed: self.posed.means.address(),
            n: self.n,
            _pad: 0,
        };
        rec.dispatch_1d(&k::LBS_FWD, &push, self.n as u64, 256)
    }

    /// Records the backward: `v_posed` [N,3] to `v_means` [N,3] (canonical means and offsets)
    /// and `v_transforms` [55,12].
    pub fn record_skin_bwd(&self, rec: &mut Recorder, v_posed: &Buffer, v_means: &Buffer, v_transforms: &Buffer) -> Result<()> {
        rec.stage("lbs_bwd");
        let push = LbsBwdPush {
            v_posed: v_posed.address(),
            joints: self.joints.address(),
            weights: self.weights.address(),
            transforms: self.transforms.address(),
            v_means: v_means.address(),
            n: self.n,
            _pad: 0,
        };
        rec.dispatch_1d(&k::LBS_BWD, &push, self.n as u64, 256)?;
        let push = LbsBwdTransformsPush {
            v_posed: v_posed.address(),
            means: self.canonical.address(),
            offsets: self.offsets.address(),
            joints: self.joints.address(),
            weights: self.weights.address(),
            v_transforms: v_transforms.address(),
            n: self.n,
            _pad: 0,
        };
        rec.dispatch(&k::LBS_BWD_TRANSFORMS, &[], &push, [NUM_JOINTS as u32, 1, 1])
    }
}
