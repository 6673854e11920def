//! The release's colour regulariser on the GPU (`color_reg`): listed Gaussians' colours pulled
//! towards a detached target, its value a mean into a slot of the caller's values and its
//! weighted gradient added to the colours' gradient. `hand_rgb_reg` lists the hands and targets
//! their `rgb_aux` colours.
use super::loss::record_sum;
use crate::device::{Buffer, Device, Recorder};
use crate::Result;
use persona_kernels::ColorRegPush;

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
