//! The release's colour regulariser on the GPU (`color_reg`): listed Gaussians' colours pulled
//! towards a detached target, its value a mean into a slot of the caller's values and its
//! weighted gradient added to the colours' gradient. `hand_rgb_reg` lists the hands and targets
//! their `rgb_aux` colours; `mouth_in_rgb_reg` (`MouthReg`) lists the inner mouth and targets
//! the mean colour of the ring around it, computed in the same recording.
use super::loss::record_sum;
use crate::device::{Buffer, Device, Recorder};
use crate::Result;
use persona_kernels::{ColorRegPush, GatherRowsPush};

/// A list of Gaussians and their target colours, with the reduction's scratch.
pub struct ColorReg {
    pub m: u32,
    idx: Buffer,
    target: Buffer,
    terms: Buffer,
    partial: Buffer,
}

impl ColorReg {
    /// `idx` [M] distinct Gaussians, `target` [N,3] colours in [0, 1]; None for an empty list.
    pub fn new(dev: &Device, name: &str, idx: &[u32], target: &[f32]) -> Result<Option<ColorReg>> {
        if idx.is_empty() {
            return Ok(None);
        }
        let count = 3 * idx.len() as u64;
        Ok(Some(ColorReg {
            m: idx.len() as u32,
            idx: Buffer::from_slice(dev, &format!("{name}.idx"), idx)?,
            target: Buffer::from_slice(dev, &format!("{name}.target"), target)?,
            terms: Buffer::new(dev, &format!("{name}.terms"), count * 4)?,
            partial: Buffer::new(dev, &format!("{name}.partial"), 2 * (count.div_ceil(4096) * 4).next_multiple_of(16))?,
        }))
    }

    /// Records the term on colours `rgb` [N,stride] (channels 0..2): its mean into `values` at
    /// byte `slot`, `weight` times its gradient added to `v_rgb` [N,stride].
    #[allow(clippy::too_many_arguments)]
    pub fn record(&self, rec: &mut Recorder, rgb: &Buffer, stride: u32, v_rgb: &Buffer, weight: f32, values: &Buffer, slot: u64) -> Result<()> {
        self.record_to(rec, rgb, stride, (&self.target, 0, 3), v_rgb, weight, values, slot)
    }

    /// `record` towards a target the step computes: `target` = (buffer [N,stride], the first
    /// channel, stride), e.g. the training render's live `rgb_aux` channels.
    #[allow(clippy::too_many_arguments)]
    pub fn record_to(&self, rec: &mut Recorder, rgb: &Buffer, stride: u32, target: (&Buffer, u32, u32), v_rgb: &Buffer, weight: f32, values: &Buffer, slot: u64) -> Result<()> {
        rec.stage("color_reg");
        let count = 3 * self.m;
        let push = ColorRegPush {
            idx: self.idx.gpu(),
            rgb: rgb.gpu(),
            target: target.0.gpu_at(4 * target.1 as u64),
            terms: self.terms.gpu(),
            v_rgb: v_rgb.gpu(),
            m: self.m,
            stride,
            scale: 2.0 * weight / count as f32,
            target_stride: target.2,
        };
        rec.dispatch(&push, count as u64)?;
        record_sum(rec, &self.terms, count, 1.0 / count as f32, &self.partial, values, slot)
    }
}

/// The release's `mouth_in_rgb_reg`: the inner mouth's colours towards the mean colour of the
/// ring around it (`is_mouth_out`, detached), so the inside of the mouth, which the frames
/// rarely show, takes the lips' and skin's colour instead of staying as it started.
pub struct MouthReg {
    reg: ColorReg,
    /// [M_out] u32 the ring; [M_out] f32 per channel its colours; [4] f32 their mean.
    out_idx: Buffer,
    out_m: u32,
    gathered: [Buffer; 3],
    mean: Buffer,
    partial: Buffer,
}

impl MouthReg {
    /// `inner` and `ring` [M] distinct Gaussians; None when either is empty.
    pub fn new(dev: &Device, inner: &[u32], ring: &[u32]) -> Result<Option<MouthReg>> {
        if ring.is_empty() {
            return Ok(None);
        }
        let Some(reg) = ColorReg::new(dev, "reg.mouth_rgb", inner, &[0.0; 3])? else { return Ok(None) };
        let m = ring.len() as u64;
        let g = |c: usize| Buffer::new(dev, &format!("reg.mouth_ring_{c}"), m * 4);
        Ok(Some(MouthReg {
            reg,
            out_idx: Buffer::from_slice(dev, "reg.mouth_ring", ring)?,
            out_m: ring.len() as u32,
            gathered: [g(0)?, g(1)?, g(2)?],
            mean: Buffer::new(dev, "reg.mouth_ring_mean", 16)?,
            partial: Buffer::new(dev, "reg.mouth_partial", 2 * (m.div_ceil(4096) * 4).next_multiple_of(16))?,
        }))
    }

    /// Records the term on colours `rgb` [N,stride] (channels 0..2): the ring's mean colour,
    /// then the inner mouth towards it, its mean into `values` at byte `slot` and `weight`
    /// times its gradient added to `v_rgb` [N,stride].
    #[allow(clippy::too_many_arguments)]
    pub fn record(&self, rec: &mut Recorder, rgb: &Buffer, stride: u32, v_rgb: &Buffer, weight: f32, values: &Buffer, slot: u64) -> Result<()> {
        rec.stage("gather_rows");
        for (c, g) in self.gathered.iter().enumerate() {
            let push = GatherRowsPush { idx: self.out_idx.gpu(), src: rgb.gpu(), dst: g.gpu(), m: self.out_m, channels: 1, src_stride: stride, src_offset: c as u32, dst_stride: 1, dst_offset: 0, scatter: 0, _pad: 0 };
            rec.dispatch(&push, self.out_m as u64)?;
        }
        for (c, g) in self.gathered.iter().enumerate() {
            record_sum(rec, g, self.out_m, 1.0 / self.out_m as f32, &self.partial, &self.mean, 4 * c as u64)?;
        }
        // One target for every listed Gaussian: stride 0.
        self.reg.record_to(rec, rgb, stride, (&self.mean, 0, 0), v_rgb, weight, values, slot)
    }

    /// The last step's target, the ring's mean colour.
    pub fn target(&self, dev: &Device) -> Result<Vec<f32>> {
        self.mean.read_vec(dev, 3)
    }
}
