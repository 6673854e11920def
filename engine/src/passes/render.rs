//! The forward renderer: project, depth sort, intersection offsets, emission, tile sort, tile
//! ranges, rasterization, recorded into one command buffer with no readback inside the frame.
//! After the frame one u32 (the intersections requested) is read: when it passed the capacity
//! the buffers grow and the frame is rendered again.
use super::sort::{RadixSort, Scan};
use crate::device::{Buffer, Device, Recorder, StageTimes, Texels};
use crate::scene::{Camera, Gaussians, RenderSettings, NEAR};
use crate::{Error, Result};
use persona_kernels::{EmitIsectsPush, Frame as FrameParams, GatherCountsPush, IsectGaussiansPush, ProjectFwdPush, ProjectFwdSpec, RasterizeFwdPush, RasterizeFwdSpec, TileListPush, TileRangesPush, TILE};

/// Longest tile walk a CPU Vulkan device (lavapipe) renders correctly: llvmpipe ends an
/// invocation's loops after 65,535 iterations in all. The forward reports the larger of its
/// tile's list length and its loop rounds (culling lists up to 29,999 entries: two rounds per
/// subgroup's worth of entries it tests, one per entry it blends; one per entry on a longer
/// list); the backward walks at most the entries the forward reached, once each, plus one
/// round per 16-entry batch and 256 for the tile's longest walk.
pub const LAVAPIPE_MAX_LIST: u32 = 60_000;

/// Refuses `n` Gaussians of `channels` features before anything is built for them: the largest
/// per-Gaussian buffer (the backward's splat gradient, `splat_grad_stride` floats each) must fit one
/// device allocation. A request beyond it used to build the cloud on the host first and die
/// there (1e9 Gaussians: 24 GB, then killed).
pub fn check_gaussians(dev: &crate::Device, n: usize, channels: usize) -> Result<()> {
    let per = 4 * persona_kernels::splat_grad_stride(channels as u32) as u64;
    let limit = dev.info().max_allocation;
    if limit > 0 && (n as u64).saturating_mul(per) > limit {
        return Err(Error::Limit { what: format!("{n} Gaussians ({per} bytes each in the largest per-Gaussian buffer)"), size: n as u64 * per, limit });
    }
    Ok(())
}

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

    /// The Gaussians back on the host (after the work that wrote them).
    pub fn download(&self, dev: &Device) -> Result<Gaussians> {
        let n = self.n as usize;
        Ok(Gaussians {
            means: self.means.read_vec(dev, 3 * n)?,
            sigmas: self.sigmas.read_vec(dev, n)?,
            opacities: self.opacities.read_vec(dev, n)?,
            features: self.features.read_vec(dev, n * self.channels as usize)?,
            channels: self.channels as usize,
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

/// What one forward render leaves for the losses and the backward (gsplat's saved tensors):
/// the sorted intersections, the projection, and the per-pixel state, by handle. A later frame
/// may reuse or replace the renderer's buffers; a `Forward` keeps the ones it names alive.
#[derive(Clone)]
pub struct Forward {
    pub width: u32,
    pub height: u32,
    pub channels: u32,
    /// Gaussians rendered.
    pub n: u32,
    /// Room for intersections this frame had.
    pub capacity: u32,
    /// `FrameParams` of the frame.
    pub frame: Buffer,
    /// [N,8] f32 projected splats.
    pub splat2d: Buffer,
    /// [N] u32 tiles each Gaussian touches.
    pub tile_counts: Buffer,
    /// [N] u32 Gaussians in depth order.
    pub gaussian_from_rank: Buffer,
    /// [N] u32 first intersection of each depth rank.
    pub isect_offsets: Buffer,
    /// [capacity] u32 emission index of each tile-sorted intersection.
    pub emit_from_isect: Buffer,
    /// [capacity] u32 Gaussian of each tile-sorted intersection.
    pub gaussian_from_isect: Buffer,
    /// The tile sort's state: intersections requested at 1.
    pub isect_state: Buffer,
    /// [tiles, 2] u32 each tile's intersection range.
    pub tile_ranges: Buffer,
    /// [H,W,C] f32
    pub features: Buffer,
    /// [H,W] f32
    pub alpha: Buffer,
    /// [H,W] f32
    pub depth: Buffer,
    /// [H,W] f32 final transmittance.
    pub transmittance: Buffer,
    /// [H,W] u32 intersections each pixel consumed.
    pub last: Buffer,
    /// [1] u32 the longest tile list.
    pub longest: Buffer,
    /// The tiles the forward rasterized and their indirect dispatch ([tiles] u32, [3] u32),
    /// where it took only those with splats (a CPU device's layout); the backward takes the
    /// same. None: every tile.
    pub tile_list: Option<(Buffer, Buffer)>,
    /// [H,W,C] f32 the per-pixel background it was composited over (None: the settings').
    pub background: Option<Buffer>,
    /// What rendering it took (filled in after its fence).
    pub stats: FrameStats,
    dev: Device,
}

impl std::fmt::Debug for Forward {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Forward {{ {}x{}x{}, {} Gaussians, {:?} }}", self.width, self.height, self.channels, self.n, self.stats)
    }
}

impl Forward {
    /// Reads the images back.
    pub fn images(&self) -> Result<Images> {
        let (w, h, c) = (self.width, self.height, self.channels);
        let px = (w * h) as usize;
        Ok(Images {
            width: w,
            height: h,
            channels: c as usize,
            features: self.features.read_vec(&self.dev, px * c as usize)?,
            alpha: self.alpha.read_vec(&self.dev, px)?,
            depth: self.depth.read_vec(&self.dev, px)?,
        })
    }

    /// Replaces the feature image [H,W,C] (to evaluate losses on given images).
    /// The (pixel, list entry) evaluations the forward made (counted by `rasterize_fwd`: each
    /// pixel walks its tile's list until its transmittance runs out), and those the backward
    /// makes (each pixel's entries up to its last blended one, the sum of `last`). Readbacks,
    /// for benchmarks.
    pub fn evaluations(&self) -> Result<(u64, u64)> {
        let fwd = self.longest.read_vec::<u32>(&self.dev, 2)?[1] as u64;
        let last: Vec<u32> = self.last.read_vec(&self.dev, (self.width * self.height) as usize)?;
        Ok((fwd, last.iter().map(|&x| x as u64).sum()))
    }

    pub fn overwrite_features(&self, features: &[f32]) -> Result<()> {
        let (w, h, c) = (self.width, self.height, self.channels);
        if features.len() != (w * h * c) as usize {
            return Err(Error::Invalid(format!("{} values for a {w}x{h}x{c} frame", features.len())));
        }
        self.features.write(&self.dev, 0, bytemuck::cast_slice(features))
    }

    /// The projection: splat2d [N,8] f32 and tile counts [N] (tests compare them with
    /// `cpu::project`).
    pub fn projection(&self) -> Result<(Vec<f32>, Vec<u32>)> {
        Ok((self.splat2d.read_vec(&self.dev, self.n as usize * 8)?, self.tile_counts.read_vec(&self.dev, self.n as usize)?))
    }

    /// Final transmittance and consumed-list counts (what the backward starts from).
    pub fn saved_state(&self) -> Result<(Vec<f32>, Vec<u32>)> {
        let px = (self.width * self.height) as usize;
        Ok((self.transmittance.read_vec(&self.dev, px)?, self.last.read_vec(&self.dev, px)?))
    }
}

struct PerGaussian {
    n: u32,
    n_buf: Buffer,
    splat2d: Buffer,
    tile_rect: Buffer,
    tile_counts: Buffer,
    depth_keys: Buffer,
    depth_vals: Buffer,
    /// Tile counts by depth rank, scanned in place into each rank's first emission index.
    counts_by_rank: Buffer,
    offsets_scan: Scan,
    depth_sort: RadixSort,
}

struct PerIsect {
    capacity: u32,
    isect_tiles: Buffer,
    /// Emission index of each intersection: the tile sort's values.
    emit_from_isect: Buffer,
    gaussian_from_emit: Buffer,
    /// Written from the sorted emission indices after the tile sort.
    gaussian_from_isect: Buffer,
    tile_sort: RadixSort,
}

/// One frame slot's per-pixel outputs (one per frame in flight).
struct PerPixel {
    key: (u32, u32, u32),
    /// [1] u32 the frame's longest tile list.
    longest: Buffer,
    /// [8] u32 a copy of the tile sort's state (requested intersections at 1), with frames in
    /// flight, whose sort state the next frame overwrites.
    state: Buffer,
    tile_ranges: Buffer,
    features: Buffer,
    alpha: Buffer,
    depth: Buffer,
    transmittance: Buffer,
    last: Buffer,
    /// [tiles] u32 the tiles with splats (tile_list's), and [3] u32 its indirect dispatch.
    tile_list: Buffer,
    tile_args: Buffer,
}

/// How the forward writes an empty tile's features without rasterizing it.
enum EmptyTiles {
    /// A copy of the per-pixel background.
    Copy(Buffer),
    /// Every channel's background value (the same bits).
    Fill(u32),
}

/// Most tiles a tile list takes (one indirect dispatch dimension of workgroups); past it every
/// tile is rasterized.
const MAX_LISTED_TILES: u32 = 65_535;

/// Renders Gaussians; keeps its buffers between frames and grows them as needed.
pub struct Renderer {
    pub(crate) dev: Device,
    frame: Buffer,
    gauss: Option<PerGaussian>,
    isect: Option<PerIsect>,
    /// Output sets, one per frame in flight; `slot` is the next frame's.
    pixel: Vec<PerPixel>,
    slot: usize,
    in_flight: usize,
    /// Set after the first render; a fixed capacity disables growth (for tests of overflow).
    min_capacity: u32,
    /// Times the current frame was recorded again after an overflow.
    rerenders: u32,
}

impl Renderer {
    pub fn new(dev: &Device) -> Result<Renderer> {
        Ok(Renderer {
            dev: dev.clone(),
            frame: Buffer::new(dev, "frame", std::mem::size_of::<FrameParams>() as u64)?,
            gauss: None,
            isect: None,
            pixel: Vec::new(),
            slot: 0,
            in_flight: 1,
            min_capacity: 1 << 16,
            rerenders: 0,
        })
    }

    /// Starts the intersection buffers this small (they grow on overflow).
    pub fn set_initial_capacity(&mut self, capacity: u32) {
        self.min_capacity = capacity.max(1);
        self.isect = None;
    }

    /// Output sets kept so that `n` frames can be in flight: a frame's images, final
    /// transmittance and counters stay intact until `n` frames later. Its intersection lists
    /// and projection are shared and overwritten by the next frame, so a backward must run
    /// before the next frame is recorded.
    pub fn set_frames_in_flight(&mut self, n: usize) {
        self.in_flight = n.max(1);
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
            });
        }
        let key = (cam.width, cam.height, g.channels);
        if self.pixel.len() != self.in_flight || self.pixel.iter().any(|p| p.key != key) {
            self.pixel.clear();
        }
        while self.pixel.len() < self.in_flight {
            let px = cam.width as u64 * cam.height as u64;
            let tiles = cam.width.div_ceil(TILE) as u64 * cam.height.div_ceil(TILE) as u64;
            self.pixel.push(PerPixel {
                key,
                longest: Buffer::new(dev, "frame_longest_list", 16)?,
                state: Buffer::new(dev, "frame_isect_state", 32)?,
                tile_ranges: Buffer::new(dev, "tile_ranges", tiles * 8)?,
                features: Buffer::new(dev, "out_features", px * g.channels as u64 * 4)?,
                alpha: Buffer::new(dev, "out_alpha", px * 4)?,
                depth: Buffer::new(dev, "out_depth", px * 4)?,
                transmittance: Buffer::new(dev, "out_transmittance", px * 4)?,
                last: Buffer::new(dev, "out_last", px * 4)?,
                tile_list: Buffer::new(dev, "tile_list", tiles * 4)?,
                tile_args: Buffer::new(dev, "tile_args", 16)?,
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
        });
        Ok(())
    }

    /// Renders `g` seen by `cam` in one recording (again, with grown buffers, when its
    /// intersections overflowed); the images stay on the GPU until `Forward::images`. Drivers
    /// that add passes to the frame's recording use `record_frame` and `finish` themselves.
    pub fn render(&mut self, g: &GpuGaussians, cam: &Camera, s: &RenderSettings, timed: bool) -> Result<Forward> {
        loop {
            let mut rec = self.dev.recorder()?;
            if timed {
                rec = rec.with_timestamps()?;
            }
            let mut fwd = self.record_frame(&mut rec, g, cam, s)?;
            let stages = rec.submit()?;
            if self.finish(&mut fwd, stages)? {
                return Ok(fwd);
            }
        }
    }

    /// Records a whole frame of `g` seen by `cam` into `rec`: its constants (inside the command
    /// stream) and the forward. Once the recording's fence has passed, `finish` tells whether
    /// the frame is complete or must be recorded again (with whatever used its output).
    pub fn record_frame(&mut self, rec: &mut Recorder, g: &GpuGaussians, cam: &Camera, s: &RenderSettings) -> Result<Forward> {
        self.record_frame_over(rec, g, cam, s, None)
    }

    /// `record_frame` composited over a per-pixel background [H,W,C] instead of the settings'
    /// constant one (training: the frame itself behind the colours, the release's `img_w_bg`);
    /// the backward takes its gradient through the transmittance as for a constant one.
    pub fn record_frame_over(&mut self, rec: &mut Recorder, g: &GpuGaussians, cam: &Camera, s: &RenderSettings, background: Option<&Buffer>) -> Result<Forward> {
        cam.validate("camera")?;
        if let Some(b) = background {
            let want = cam.width as u64 * cam.height as u64 * g.channels as u64 * 4;
            if b.size() < want {
                return Err(Error::Invalid(format!("background image {}: {} bytes, {want} expected ([H,W,C] f32)", b.name(), b.size())));
            }
        }
        s.validate("render settings", g.channels as usize)?;
        let px = cam.width as u64 * cam.height as u64 * g.channels as u64 * 4;
        if px > self.dev.info().max_allocation {
            return Err(Error::Limit { what: "image buffer".into(), size: px, limit: self.dev.info().max_allocation });
        }
        self.ensure(g, cam)?;
        self.slot = (self.slot + 1) % self.in_flight;
        // In the command stream: no staging submit where memory is not host-visible, and
        // an earlier frame's constants stay intact until its work is done.
        rec.update(&self.frame, 0, bytemuck::bytes_of(&frame_params(g, cam, s, self.capacity())));
        // An empty tile's pixels, where the rasterizers take only the tiles with splats: the
        // background (a copy of the per-pixel one, or the settings' value where every channel
        // has the same one, a fill).
        let bits: Vec<u32> = (0..g.channels as usize).map(|c| s.background.get(c).copied().unwrap_or(0.0).to_bits()).collect();
        let empty = match background {
            Some(b) => Some(EmptyTiles::Copy(b.clone())),
            None if bits.iter().all(|&b| b == bits[0]) => Some(EmptyTiles::Fill(bits[0])),
            None => None,
        };
        self.record_forward(rec, g, cam, background, empty)
    }

    /// After the fence of the recording that holds `fwd`: `true` when the frame is complete (its
    /// stats filled in); `false` when its intersections overflowed: the buffers have grown and
    /// the frame must be recorded again. Errors when a CPU device's loop limit was passed.
    pub fn finish(&mut self, fwd: &mut Forward, stages: StageTimes) -> Result<bool> {
        let requested: u32 = fwd.isect_state.read_vec::<u32>(&self.dev, 2)?[1];
        if requested > fwd.capacity {
            self.rerenders += 1;
            let grown = (requested as u64 + requested as u64 / 4).next_power_of_two().min(u32::MAX as u64) as u32;
            self.grow(grown.max(self.capacity()))?;
            return Ok(false);
        }
        let longest: u32 = fwd.longest.read_vec::<u32>(&self.dev, 1)?[0];
        if self.dev.info().kind == "CPU" && longest > LAVAPIPE_MAX_LIST {
            return Err(Error::Limit { what: "a tile's list on a CPU Vulkan device (its loops stop after 65,535 iterations)".into(), size: longest as u64, limit: LAVAPIPE_MAX_LIST as u64 });
        }
        fwd.stats = FrameStats { n_isects: requested, rerenders: std::mem::take(&mut self.rerenders), stages };
        Ok(true)
    }

    /// Records the forward of `g` seen by `cam` (the frame parameters already written) and
    /// returns what it leaves for losses and the backward. `empty`: how an empty tile's
    /// features can be written without the rasterizer (None: every tile is rasterized).
    fn record_forward(&self, rec: &mut Recorder, g: &GpuGaussians, cam: &Camera, background: Option<&Buffer>, empty: Option<EmptyTiles>) -> Result<Forward> {
        let (pg, pi, pp) = (self.gauss.as_ref().unwrap(), self.isect.as_ref().unwrap(), &self.pixel[self.slot % self.pixel.len()]);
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
        };
        // Texels where the driver's storage loads loop over the lanes (Mesa 22.3); the means,
        // [N,3], as three-channel features are (a vec3 texel each where the device has them).
        let means = Texels::features(&g.means, 3);
        let spec = ProjectFwdSpec { mean_texel: means.floats_per_texel() };
        let texels = [means, Texels::floats(&g.sigmas), Texels::floats(&g.opacities)];
        rec.dispatch_lane_texels_spec(&persona_kernels::PROJECT_FWD_TEXELS, &project, &spec, &texels, n)?;

        rec.stage("sort_depth");
        let by_depth = pg.depth_sort.record_indexed(rec, &pg.depth_keys, &pg.depth_vals, &pg.n_buf, 32)?;
        let gaussian_from_rank = &by_depth.vals;

        rec.stage("isect_offsets");
        let gather = GatherCountsPush {
            tile_counts: pg.tile_counts.gpu(),
            gaussian_from_rank: gaussian_from_rank.gpu(),
            counts_by_rank: pg.counts_by_rank.gpu(),
            n: g.n,
            _pad: 0,
        };
        let texels = [Texels::u32s(&pg.tile_counts), Texels::u32s(gaussian_from_rank)];
        rec.dispatch_lane_texels(&persona_kernels::GATHER_COUNTS_TEXELS, &gather, &texels, n)?;
        pg.offsets_scan.record(rec, &pg.counts_by_rank)?;

        rec.stage("emit_isects");
        let emit = EmitIsectsPush {
            frame: self.frame.gpu(),
            gaussian_from_rank: gaussian_from_rank.gpu(),
            isect_offsets: pg.counts_by_rank.gpu(),
            tile_rect: pg.tile_rect.gpu(),
            isect_tiles: pi.isect_tiles.gpu(),
            gaussian_from_emit: pi.gaussian_from_emit.gpu(),
        };
        let texels = [Texels::u32s(gaussian_from_rank), Texels::u32s(&pg.counts_by_rank), Texels::uvec4s(&pg.tile_rect)];
        rec.dispatch_lane_texels(&persona_kernels::EMIT_ISECTS_TEXELS, &emit, &texels, n)?;

        rec.stage("sort_tiles");
        let tiles = cam.width.div_ceil(TILE) * cam.height.div_ceil(TILE);
        let bits = 32 - (tiles.max(2) - 1).leading_zeros();
        let by_tile = pi.tile_sort.record_indexed(rec, &pi.isect_tiles, &pi.emit_from_isect, pg.offsets_scan.total(), bits)?;
        let sorted_tiles = &by_tile.keys;

        rec.stage("tile_ranges");
        let gather = IsectGaussiansPush {
            emit_from_isect: by_tile.vals.gpu(),
            gaussian_from_emit: pi.gaussian_from_emit.gpu(),
            state: by_tile.state.gpu(),
            gaussian_from_isect: pi.gaussian_from_isect.gpu(),
        };
        let ranges = TileRangesPush {
            isect_tiles: sorted_tiles.gpu(),
            state: by_tile.state.gpu(),
            tile_ranges: pp.tile_ranges.gpu(),
        };
        rec.fill(&pp.tile_ranges, 0);
        if rec.lane_texels(&[&by_tile.vals, &pi.gaussian_from_emit, sorted_tiles]) {
            let texels = [Texels::u32s(&by_tile.vals), Texels::u32s(&pi.gaussian_from_emit)];
            rec.dispatch_indirect_texels(&persona_kernels::ISECT_GAUSSIANS_TEXELS, &gather, &Default::default(), &texels, &by_tile.state, 8)?;
            rec.dispatch_indirect_texels(&persona_kernels::TILE_RANGES_TEXELS, &ranges, &Default::default(), &[Texels::u32s(sorted_tiles)], &by_tile.state, 8)?;
        } else {
            rec.dispatch_indirect(&gather, &by_tile.state, 8)?;
            rec.dispatch_indirect(&ranges, &by_tile.state, 8)?;
        }

        rec.stage("rasterize_fwd");
        rec.fill(&pp.longest, 0);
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
            stats: pp.longest.gpu(),
            background: background.map_or(Default::default(), |b| b.gpu()),
            tile_list: Default::default(),
        };
        let (isects, splats, features) = (&pi.gaussian_from_isect, &pg.splat2d, &g.features);
        let feat_texels = Texels::features(features, g.channels);
        // Broadcasts from the lane that tested an entry where they gather (Mesa 25: `bench splat`'s
        // raster 133 -> 109 ms); on Mesa 22.3 each is a loop over the lanes (13% slower).
        let spec = RasterizeFwdSpec { channels: g.channels, feat_texel: feat_texels.floats_per_texel(), broadcast: rec.broadcasts_gather(), signed_t: !rec.broadcasts_gather() };
        // A CPU device's layout reads each list entry's splat from texels; a GPU stages them in
        // shared memory.
        let mut tile_list = None;
        if rec.texel_layout(&[isects, splats, features]) {
            let texels = [Texels::u32s(isects), Texels::vec4s(splats), feat_texels];
            match empty {
                // Only the tiles that hold splats (tile_list; one indirect dispatch dimension),
                // the others' pixels filled here: on llvmpipe an empty tile's workgroup costs
                // about what a full one's does (an empty 512x512 frame took 7 ms).
                Some(empty) if tiles <= MAX_LISTED_TILES => {
                    rec.update(&pp.tile_args, 0, bytemuck::cast_slice(&[0u32, 1, 1]));
                    let list = TileListPush { tile_ranges: pp.tile_ranges.gpu(), list: pp.tile_list.gpu(), args: pp.tile_args.gpu(), tiles, _pad: 0 };
                    rec.dispatch(&list, tiles as u64)?;
                    match &empty {
                        EmptyTiles::Copy(b) => rec.copy(b, 0, &pp.features, 0, pp.features.size()),
                        EmptyTiles::Fill(bits) => rec.fill(&pp.features, *bits),
                    }
                    rec.fill(&pp.alpha, 0);
                    rec.fill(&pp.depth, 0);
                    rec.fill(&pp.transmittance, 1f32.to_bits());
                    rec.fill(&pp.last, 0);
                    let raster = RasterizeFwdPush { tile_list: pp.tile_list.gpu(), ..raster };
                    rec.dispatch_indirect_texels(&persona_kernels::RASTERIZE_FWD_TEXELS, &raster, &spec, &texels, &pp.tile_args, 0)?;
                    tile_list = Some((pp.tile_list.clone(), pp.tile_args.clone()));
                }
                _ => rec.dispatch_texels(&persona_kernels::RASTERIZE_FWD_TEXELS, &raster, &spec, &texels, (cam.width, cam.height))?,
            }
        } else {
            rec.dispatch_spec(&raster, &spec, (cam.width, cam.height))?;
        }
        if self.in_flight > 1 {
            rec.copy(&by_tile.state, 0, &pp.state, 0, 32);
        }
        Ok(Forward {
            width: cam.width,
            height: cam.height,
            channels: g.channels,
            n: g.n,
            capacity: pi.capacity,
            frame: self.frame.clone(),
            splat2d: pg.splat2d.clone(),
            tile_counts: pg.tile_counts.clone(),
            gaussian_from_rank: by_depth.vals.clone(),
            isect_offsets: pg.counts_by_rank.clone(),
            emit_from_isect: by_tile.vals.clone(),
            gaussian_from_isect: pi.gaussian_from_isect.clone(),
            isect_state: if self.in_flight > 1 { pp.state.clone() } else { by_tile.state.clone() },
            tile_ranges: pp.tile_ranges.clone(),
            features: pp.features.clone(),
            alpha: pp.alpha.clone(),
            depth: pp.depth.clone(),
            transmittance: pp.transmittance.clone(),
            last: pp.last.clone(),
            longest: pp.longest.clone(),
            tile_list,
            background: background.cloned(),
            stats: FrameStats::default(),
            dev: self.dev.clone(),
        })
    }

}

fn frame_params(g: &GpuGaussians, cam: &Camera, s: &RenderSettings, capacity: u32) -> FrameParams {
    let mut background = [0.0f32; 16];
    background[..s.background.len()].copy_from_slice(&s.background);
    FrameParams {
        rot: cam.rotation_row_major().map(|v| v as f32),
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
