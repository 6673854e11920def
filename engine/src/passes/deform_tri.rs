//! The triplane's gradient in a fixed order (the deterministic mode of the network's batched
//! backward, and its default on a CPU device, where it is also twice as fast as the atomics,
//! each a compare-and-swap loop). `deform_bwd_triplane` adds each (Gaussian, plane, channel,
//! tap) with a float atomic, in whatever order the threads reach a texel, so two runs differ in
//! the last bits and training drifts apart. Here every (Gaussian, plane) is keyed by the cell
//! its taps start from (`deform_tri_keys`), the keys are sorted stably (entries of a cell in
//! index order), the cells' ranges found (`tile_ranges`), and each texel sums the entries of
//! its four cells in that order, every channel (`deform_bwd_triplane_gather`), from the
//! features' gradients that every batch's dense layer wrote item-major (`dtri_at`), so an
//! entry's channels lie together.
use super::sort::RadixSort;
use crate::device::{Buffer, Device, Recorder, Texels};
use crate::{Error, Result};
use persona_kernels::{self as k, BufferRef, DeformBwdTriplaneGatherPush, DeformBwdTriplaneGatherSpec, DeformTriKeysPush, TileRangesPush};

/// Most Gaussians the gather takes on a CPU device: a texel's loop steps four entries a round,
/// and software Vulkan stops an invocation's loops after 65,535 iterations.
pub(super) const MAX_GAUSSIANS_CPU: u32 = 4 * 60_000;

/// Working memory of the ordered triplane gradient for `n` Gaussians.
pub struct TriGather {
    n: u32,
    res: u32,
    channels: u32,
    /// Triplane cells, 3 (R + 1)^2 (taps from -1 to R - 1 on each axis); the key past them
    /// marks an entry that adds nothing.
    cells: u32,
    keys: Buffer,
    vals: Buffer,
    frs: Buffer,
    count: Buffer,
    sort: RadixSort,
    ranges: Buffer,
    /// [N, 3C] f32 the features' gradients, item-major (each batch's dense layer writes its
    /// Gaussians' rows, `dtri_at`).
    dtri: Buffer,
}

impl TriGather {
    pub fn new(dev: &Device, n: u32, res: u32, channels: u32) -> Result<TriGather> {
        if dev.info().cpu_layouts && n > MAX_GAUSSIANS_CPU {
            return Err(Error::Invalid(format!(
                "deterministic mode with the deformation network: {n} Gaussians, at most {MAX_GAUSSIANS_CPU} on a CPU device (its loop limit)"
            )));
        }
        let entries = 3 * n.max(1);
        let cells = 3 * (res + 1) * (res + 1);
        Ok(TriGather {
            n,
            res,
            channels,
            cells,
            keys: Buffer::new(dev, "deform.tri_keys", entries as u64 * 4)?,
            vals: Buffer::new(dev, "deform.tri_vals", entries as u64 * 4)?,
            frs: Buffer::new(dev, "deform.tri_frs", entries as u64 * 8)?,
            count: Buffer::new(dev, "deform.tri_count", 16)?,
            sort: RadixSort::new(dev, "deform.tri_sort", entries)?,
            ranges: Buffer::new(dev, "deform.tri_ranges", (cells as u64 + 1) * 8)?,
            dtri: Buffer::new(dev, "deform.tri_dtri", n.max(1) as u64 * 3 * channels as u64 * 4)?,
        })
    }

    /// Where a batch from Gaussian `first` writes its features' gradients ([count, 3C],
    /// item-major, in the [N, 3C] array the gather reads).
    pub fn dtri_at(&self, first: u32) -> persona_kernels::F32Buf {
        persona_kernels::F32Buf::from_address(self.dtri.address() + first as u64 * 3 * self.channels as u64 * 4)
    }

    /// After every batch: the keys, their sort, the cells' ranges and the gradient itself into
    /// `d_triplane` ([3, R, R, C], every texel written).
    pub fn record_gather(&self, rec: &mut Recorder, points: &Buffer, dominant: &Buffer, d_triplane: &Buffer) -> Result<()> {
        let (n, r, c, cells) = (self.n, self.res, self.channels, self.cells);
        rec.stage("deform_bwd_triplane");
        let keys = DeformTriKeysPush {
            points: points.gpu(),
            dominant: dominant.gpu(),
            keys: self.keys.gpu(),
            vals: self.vals.gpu(),
            frs: self.frs.gpu(),
            n,
            res: r,
            skip: cells,
            _pad: 0,
        };
        rec.dispatch(&keys, 3 * n as u64)?;
        rec.fill(&self.count, 3 * n);
        let bits = 32 - cells.leading_zeros();
        let sorted = self.sort.record(rec, &self.keys, &self.vals, &self.count, bits)?;
        rec.fill(&self.ranges, 0);
        let ranges = TileRangesPush { isect_tiles: sorted.keys.gpu(), state: sorted.state.gpu(), tile_ranges: self.ranges.gpu() };
        rec.dispatch_indirect(&ranges, &sorted.state, 8)?;
        let gather = DeformBwdTriplaneGatherPush {
            ranges: self.ranges.gpu(),
            vals: sorted.vals.gpu(),
            frs: self.frs.gpu(),
            dtri: self.dtri.gpu(),
            d_triplane: d_triplane.gpu(),
            n,
            res: r,
        };
        let spec = DeformBwdTriplaneGatherSpec { channels: c };
        let texels = [Texels::u32s(&sorted.vals), Texels::floats(&self.frs), Texels::floats(&self.dtri), Texels::vec4s(&self.dtri)];
        // With C a multiple of 4 an entry's gradients come four channels a vec4 fetch, which
        // pays on Mesa 25.0.7 as well (`vec4_texels`: 0.77 of its time there, five pairs).
        rec.dispatch_vec4_texels_spec(&k::DEFORM_BWD_TRIPLANE_GATHER_TEXELS, &gather, &spec, &texels, c % 4 == 0, 3 * (r * r) as u64)
    }
}
