//! The forward renderer: project, depth sort, intersection offsets, emission, tile sort, tile
//! ranges, rasterization, recorded into one command buffer with no readback inside the frame.
//! After the frame one u32 (the intersections requested) is read: when it passed the capacity
//! the buffers grow and the frame is rendered again.
use super::sort::{RadixSort, Scan, SortedIn};
use crate::device::{Buffer, Device, Recorder, StageTimes};
use crate::scene::{Camera, Gaussians, RenderSettings, NEAR};
use crate::{Error, Result};
use persona_kernels::{EmitIsectsPush, Frame as FrameParams, RasterizeFwdSpec, GatherCountsPush, IsectGaussiansPush, ProjectFwdPush, RasterizeFwdPush, TileRangesPush, TILE};

/// Longest tile list a CPU Vulkan device (lavapipe) renders correctly: each pixel's loops run
/// once per entry (plus once per 256-entry batch), and llvmpipe ends an invocation's loops after
/// 65,535 iterations in all.
pub const LAVAPIPE_MAX_LIST: u32 = 60_000;

/// Gaussians uploaded to the GPU.
pub struct GpuGaussians {
    pub n: u32,
    pub channels: u32,
    pub means: Buffer,
    pub sigmas: Buffer,
    pub opacities: Buffer,
    pub features: Buffer,
}

impl GpuGaussians {
    pub fn upload(dev: &Device, g: &Gaussians) -> Result<GpuGaussians> {
        Ok(GpuGaussians {
            n: g.len() as u32,
            channels: g.channels as u32,
            means: Buffer::from_slice(dev, "means", &g.means)?,
            sigmas: Buffer::from_slice(dev, "sigmas", &g.sigmas)?,
            opacities: Buffer::from_slice(dev, "opacities", &g.opacities)?,
            features: Buffer::from_slice(dev, "features", &g.features)?,
        })
    }
}

/// The rendered images, row-major.
#[derive(Clone, Debug)]
pub struct Images {
    pub width: u32,
    pub height: u32,
    pub channels: usize,
    /// [H,W,C]
    pub features: Vec<f32>,
    /// [H,W]
    pub alpha: Vec<f32>,
    /// [H,W]
    pub depth: Vec<f32>,
}

/// What one `render` call did.
#[derive(Clone, Debug, Default)]
pub struct FrameStats {
    /// (tile, Gaussian) intersections of the frame.
    pub n_isects: u32,
    /// Times the frame was rendered again after an overflow.
    pub rerenders: u32,
    /// GPU time per stage of the final frame (empty without timestamps).
    pub stages: StageTimes,
}

pub(crate) struct PerGaussian {
    pub(crate) n: u32,
    n_buf: Buffer,
    pub(crate) splat2d: Buffer,
    tile_rect: Buffer,
    pub(crate) tile_counts: Buffer,
    depth_keys: Buffer,
    depth_vals: Buffer,
    /// Tile counts by depth rank, scanned in place into each rank's first emission index.
    pub(crate) counts_by_rank: Buffer,
    offsets_scan: Scan,
    depth_sort: RadixSort,
    pub(crate) depth_sorted_in: std::cell::Cell<SortedIn>,
}

impl PerGaussian {
    pub(crate) fn gaussian_from_rank(&self) -> &Buffer {
        match self.depth_sorted_in.get() {
            SortedIn::Input => &self.depth_vals,
            SortedIn::Scratch => self.depth_sort.vals_scratch(),
        }
    }
}

pub(crate) struct PerIsect {
    pub(crate) capacity: u32,
    pub(crate) isect_tiles: Buffer,
    /// Emission index of each intersection: the tile sort's values.
    pub(crate) emit_from_isect: Buffer,
    pub(crate) gaussian_from_emit: Buffer,
    /// Written from the sorted emission indices after the tile sort.
    pub(crate) gaussian_from_isect: Buffer,
    pub(crate) tile_sort: RadixSort,
    /// Where the sorted tiles and emission indices are (the sort's input or its scratch).
    pub(crate) sorted_in: std::cell::Cell<SortedIn>,
}

impl PerIsect {
    pub(crate) fn sorted_emit(&self) -> &Buffer {
        match self.sorted_in.get() {
            SortedIn::Input => &self.emit_from_isect,
            SortedIn::Scratch => self.tile_sort.vals_scratch(),
        }
    }
    pub(crate) fn sorted_tiles(&self) -> &Buffer {
        match self.sorted_in.get() {
            SortedIn::Input => &self.isect_tiles,
            SortedIn::Scratch => self.tile_sort.keys_scratch(),
        }
    }
}

pub(crate) struct PerPixel {
    pub(crate) key: (u32, u32, u32),
    pub(crate) tile_ranges: Buffer,
    pub(crate) features: Buffer,
    pub(crate) alpha: Buffer,
    pub(crate) depth: Buffer,
    pub(crate) transmittance: Buffer,
    pub(crate) last: Buffer,
}

/// Renders Gaussians; keeps its buffers between frames and grows them as needed.
pub struct Renderer {
    pub(crate) dev: Device,
    pub(crate) frame: Buffer,
    /// [1] u32: the frame's longest tile list.
    stats: Buffer,
    pub(crate) gauss: Option<PerGaussian>,
    pub(crate) isect: Option<PerIsect>,
    pub(crate) pixel: Option<PerPixel>,
    /// Set after the first render; a fixed capacity disables growth (for tests of overflow).
    min_capacity: u32,
}

impl Renderer {
    pub fn new(dev: &Device) -> Result<Renderer> {
        Ok(Renderer {
            dev: dev.clone(),
            frame: Buffer::new(dev, "frame", std::mem::size_of::<FrameParams>() as u64)?,
            stats: Buffer::new(dev, "frame_stats", 16)?,
            gauss: None,
            isect: None,
            pixel: None,
            min_capacity: 1 << 16,
        })
    }

    /// Starts the intersection buffers this small (they grow on overflow).
    pub fn set_initial_capacity(&mut self, capacity: u32) {
        self.min_capacity = capacity.max(1);
        self.isect = None;
    }

    /// Intersections the buffers hold now.
    pub fn capacity(&self) -> u32 {
        self.isect.as_ref().map_or(0, |i| i.capacity)
    }

    fn ensure(&mut self, g: &GpuGaussians, cam: &Camera) -> Result<()> {
        let dev = &self.dev;
        if self.gauss.as_ref().is_none_or(|p| p.n != g.n) {
            let n = g.n as u64;
            self.gauss = Some(PerGaussian {
                n: g.n,
                n_buf: Buffer::from_slice(dev, "n_gaussians", &[g.n])?,
                splat2d: Buffer::new(dev, "splat2d", n * 32)?,
                tile_rect: Buffer::new(dev, "tile_rect", n * 16)?,
                tile_counts: Buffer::new(dev, "tile_counts", n * 4)?,
                depth_keys: Buffer::new(dev, "depth_keys", n * 4)?,
                depth_vals: Buffer::new(dev, "depth_vals", n * 4)?,
                counts_by_rank: Buffer::new(dev, "counts_by_rank", n * 4)?,
                offsets_scan: Scan::new(dev, "isect_offsets", g.n)?,
                depth_sort: RadixSort::new(dev, "sort_depth", g.n)?,
                depth_sorted_in: std::cell::Cell::new(SortedIn::Input),
            });
        }
        let key = (cam.width, cam.height, g.channels);
        if self.pixel.as_ref().is_none_or(|p| p.key != key) {
            let px = cam.width as u64 * cam.height as u64;
            let tiles = cam.width.div_ceil(TILE) as u64 * cam.height.div_ceil(TILE) as u64;
            self.pixel = Some(PerPixel {
                key,
                tile_ranges: Buffer::new(dev, "tile_ranges", tiles * 8)?,
                features: Buffer::new(dev, "out_features", px * g.channels as u64 * 4)?,
                alpha: Buffer::new(dev, "out_alpha", px * 4)?,
                depth: Buffer::new(dev, "out_depth", px * 4)?,
                transmittance: Buffer::new(dev, "out_transmittance", px * 4)?,
                last: Buffer::new(dev, "out_last", px * 4)?,
            });
        }
        if self.isect.is_none() {
            self.grow(self.min_capacity)?;
        }
        Ok(())
    }

    fn grow(&mut self, capacity: u32) -> Result<()> {
        let limit = (self.dev.info().max_allocation / 4).min(u32::MAX as u64) as u32;
        if capacity > limit {
            return Err(Error::Limit { what: "tile intersections".into(), size: capacity as u64, limit: limit as u64 });
        }
        self.isect = None; // free the old buffers first
        let dev = &self.dev;
        self.isect = Some(PerIsect {
            capacity,
            isect_tiles: Buffer::new(dev, "isect_tiles", capacity as u64 * 4)?,
            emit_from_isect: Buffer::new(dev, "emit_from_isect", capacity as u64 * 4)?,
            gaussian_from_emit: Buffer::new(dev, "gaussian_from_emit", capacity as u64 * 4)?,
            gaussian_from_isect: Buffer::new(dev, "gaussian_from_isect", capacity as u64 * 4)?,
            tile_sort: RadixSort::new(dev, "sort_tiles", capacity)?,
            sorted_in: std::cell::Cell::new(SortedIn::Input),
        });
        Ok(())
    }

    /// Renders `g` seen by `cam`; the images stay on the GPU until `images`.
    pub fn render(&mut self, g: &GpuGaussians, cam: &Camera, s: &RenderSettings, timed: bool) -> Result<FrameStats> {
        self.render_after(g, cam, s, timed, &mut |_| Ok(()))
    }

    /// `render`, with `before` recording passes that produce `g` (skinning, deformation) into
    /// the same command buffer; they are recorded again if the frame is rendered again.
    pub fn render_after(
        &mut self,
        g: &GpuGaussians,
        cam: &Camera,
        s: &RenderSettings,
        timed: bool,
        before: &mut dyn FnMut(&mut Recorder) -> Result<()>,
    ) -> Result<FrameStats> {
        cam.validate("camera")?;
        s.validate("render settings", g.channels as usize)?;
        let px = cam.width as u64 * cam.height as u64 * g.channels as u64 * 4;
        if px > self.dev.info().max_allocation {
            return Err(Error::Limit { what: "image buffer".into(), size: px, limit: self.dev.info().max_allocation });
        }
        self.ensure(g, cam)?;
        let mut rerenders = 0;
        loop {
            let capacity = self.capacity();
            self.frame.write(&self.dev, 0, bytemuck::bytes_of(&frame_params(g, cam, s, capacity)))?;
            let mut rec = self.dev.recorder()?;
            if timed {
                rec = rec.with_timestamps()?;
            }
            before(&mut rec)?;
            self.record(&mut rec, g, cam)?;
            let stages = rec.submit()?;
            let isect = self.isect.as_ref().unwrap();
            let requested: u32 = isect.tile_sort.state().read_vec::<u32>(&self.dev, 2)?[1];
            if requested <= capacity {
                let longest: u32 = self.stats.read_vec::<u32>(&self.dev, 1)?[0];
                if self.dev.info().kind == "CPU" && longest > LAVAPIPE_MAX_LIST {
                    return Err(Error::Limit { what: "a tile's list on a CPU Vulkan device (its loops stop after 65,535 iterations)".into(), size: longest as u64, limit: LAVAPIPE_MAX_LIST as u64 });
                }
                return Ok(FrameStats { n_isects: requested, rerenders, stages });
            }
            rerenders += 1;
            let grown = (requested as u64 + requested as u64 / 4).next_power_of_two().min(u32::MAX as u64) as u32;
            self.grow(grown)?;
        }
    }

    pub(crate) fn record(&self, rec: &mut Recorder, g: &GpuGaussians, cam: &Camera) -> Result<()> {
        let (pg, pi, pp) = (self.gauss.as_ref().unwrap(), self.isect.as_ref().unwrap(), self.pixel.as_ref().unwrap());
        let n = g.n as u64;

        rec.stage("project_fwd");
        let project = ProjectFwdPush {
            frame: self.frame.gpu(),
            means: g.means.gpu(),
            sigmas: g.sigmas.gpu(),
            opacities: g.opacities.gpu(),
            splat2d: pg.splat2d.gpu(),
            tile_rect: pg.tile_rect.gpu(),
            tile_counts: pg.tile_counts.gpu(),
            depth_keys: pg.depth_keys.gpu(),
            depth_vals: pg.depth_vals.gpu(),
        };
        rec.dispatch(&project, n)?;

        rec.stage("sort_depth");
        pg.depth_sorted_in.set(pg.depth_sort.record(rec, &pg.depth_keys, &pg.depth_vals, &pg.n_buf, 32)?);
        let gaussian_from_rank = pg.gaussian_from_rank();

        rec.stage("isect_offsets");
        let gather = GatherCountsPush {
            tile_counts: pg.tile_counts.gpu(),
            gaussian_from_rank: gaussian_from_rank.gpu(),
            counts_by_rank: pg.counts_by_rank.gpu(),
            n: g.n,
            _pad: 0,
        };
        rec.dispatch(&gather, n)?;
        pg.offsets_scan.record(rec, &pg.counts_by_rank)?;

        rec.stage("emit_isects");
        let emit = EmitIsectsPush {
            frame: self.frame.gpu(),
            gaussian_from_rank: gaussian_from_rank.gpu(),
            isect_offsets: pg.counts_by_rank.gpu(),
            tile_rect: pg.tile_rect.gpu(),
            isect_tiles: pi.isect_tiles.gpu(),
            emit_from_isect: pi.emit_from_isect.gpu(),
            gaussian_from_emit: pi.gaussian_from_emit.gpu(),
        };
        rec.dispatch(&emit, n)?;

        rec.stage("sort_tiles");
        let tiles = cam.width.div_ceil(TILE) * cam.height.div_ceil(TILE);
        let bits = 32 - (tiles.max(2) - 1).leading_zeros();
        pi.sorted_in.set(pi.tile_sort.record(rec, &pi.isect_tiles, &pi.emit_from_isect, pg.offsets_scan.total(), bits)?);
        let sorted_tiles = pi.sorted_tiles();

        rec.stage("tile_ranges");
        let gather = IsectGaussiansPush {
            emit_from_isect: pi.sorted_emit().gpu(),
            gaussian_from_emit: pi.gaussian_from_emit.gpu(),
            state: pi.tile_sort.state().gpu(),
            gaussian_from_isect: pi.gaussian_from_isect.gpu(),
        };
        rec.dispatch_indirect(&gather, pi.tile_sort.state(), 8)?;
        rec.fill(&pp.tile_ranges, 0);
        let ranges = TileRangesPush {
            isect_tiles: sorted_tiles.gpu(),
            state: pi.tile_sort.state().gpu(),
            tile_ranges: pp.tile_ranges.gpu(),
        };
        rec.dispatch_indirect(&ranges, pi.tile_sort.state(), 8)?;

        rec.stage("rasterize_fwd");
        rec.fill(&self.stats, 0);
        let raster = RasterizeFwdPush {
            frame: self.frame.gpu(),
            tile_ranges: pp.tile_ranges.gpu(),
            gaussian_from_isect: pi.gaussian_from_isect.gpu(),
            splat2d: pg.splat2d.gpu(),
            features: g.features.gpu(),
            out_features: pp.features.gpu(),
            out_alpha: pp.alpha.gpu(),
            out_depth: pp.depth.gpu(),
            out_transmittance: pp.transmittance.gpu(),
            out_last: pp.last.gpu(),
            stats: self.stats.gpu(),
        };
        rec.dispatch_spec(&raster, &RasterizeFwdSpec { channels: g.channels }, (cam.width, cam.height))?;
        Ok(())
    }

    /// Reads the last frame's images back.
    pub fn images(&self) -> Result<Images> {
        let pp = self.pixel.as_ref().ok_or_else(|| Error::Invalid("no frame rendered yet".into()))?;
        let (w, h, c) = pp.key;
        let px = (w * h) as usize;
        Ok(Images {
            width: w,
            height: h,
            channels: c as usize,
            features: pp.features.read_vec(&self.dev, px * c as usize)?,
            alpha: pp.alpha.read_vec(&self.dev, px)?,
            depth: pp.depth.read_vec(&self.dev, px)?,
        })
    }

    /// Replaces the last frame's feature image [H,W,C] (to evaluate losses on given images).
    pub fn overwrite_features(&self, features: &[f32]) -> Result<()> {
        let pp = self.pixel.as_ref().ok_or_else(|| Error::Invalid("no frame rendered yet".into()))?;
        let (w, h, c) = pp.key;
        if features.len() != (w * h * c) as usize {
            return Err(Error::Invalid(format!("{} values for a {w}x{h}x{c} frame", features.len())));
        }
        pp.features.write(&self.dev, 0, bytemuck::cast_slice(features))
    }

    /// The last frame's projection: splat2d [N,8] f32 and tile counts [N] (tests compare them
    /// with `cpu::project`).
    pub fn projection(&self) -> Result<(Vec<f32>, Vec<u32>)> {
        let pg = self.gauss.as_ref().ok_or_else(|| Error::Invalid("no frame rendered yet".into()))?;
        Ok((pg.splat2d.read_vec(&self.dev, pg.n as usize * 8)?, pg.tile_counts.read_vec(&self.dev, pg.n as usize)?))
    }

    /// Final transmittance and consumed-list counts of the last frame (what a backward needs).
    pub fn saved_state(&self) -> Result<(Vec<f32>, Vec<u32>)> {
        let pp = self.pixel.as_ref().ok_or_else(|| Error::Invalid("no frame rendered yet".into()))?;
        let px = (pp.key.0 * pp.key.1) as usize;
        Ok((pp.transmittance.read_vec(&self.dev, px)?, pp.last.read_vec(&self.dev, px)?))
    }
}

fn frame_params(g: &GpuGaussians, cam: &Camera, s: &RenderSettings, capacity: u32) -> FrameParams {
    let mut background = [0.0f32; 16];
    background[..s.background.len()].copy_from_slice(&s.background);
    let r = cam.rot;
    FrameParams {
        rot: [r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2]].map(|v| v as f32),
        trans: cam.trans.map(|v| v as f32),
        fx: cam.fx as f32,
        fy: cam.fy as f32,
        cx: cam.cx as f32,
        cy: cam.cy as f32,
        filter2d: s.filter2d as f32,
        compensation: s.compensation as u32,
        filter3d: s.filter3d as f32,
        near: NEAR as f32,
        width: cam.width,
        height: cam.height,
        tiles_x: cam.width.div_ceil(TILE),
        tiles_y: cam.height.div_ceil(TILE),
        n_gaussians: g.n,
        channels: g.channels,
        isect_capacity: capacity,
        _pad0: 0,
        background,
    }
}
