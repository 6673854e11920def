//! Benchmarks behind `persona bench`: GPU timestamps per stage, medians over frames after
//! warm-up, one report shape for every subcommand.
use crate::device::{Buffer, Counts, Device, StageTimes};
use crate::passes::render::{GpuGaussians, Renderer};
use crate::passes::sort::RadixSort;
use crate::scene::RenderSettings;
use crate::scene::Camera;
use crate::synth::body_cloud;
use crate::Result;

/// What every `persona bench` subcommand reports.
#[derive(Clone, Debug)]
pub struct BenchReport {
    pub device: String,
    /// The driver and its version (`DeviceInfo::driver`).
    pub driver: String,
    pub gaussians: u64,
    pub width: u32,
    pub height: u32,
    pub frames: u32,
    /// Median milliseconds per stage, in pipeline order.
    pub stages_ms: Vec<(String, f64)>,
    /// Median GPU milliseconds of a whole frame.
    pub total_ms: f64,
    pub fps: f64,
    /// Median wall-clock milliseconds per frame, submission and wait included.
    pub wall_ms: f64,
    /// Per timed frame (or step): fence waits, barriers, and recorded commands.
    pub submits: f64,
    pub barriers: f64,
    pub commands: f64,
    /// Work counted in the last frame, for holding a figure against the machine (name, count):
    /// tile intersections, (pixel, Gaussian) evaluations, nanoseconds per evaluation.
    pub work: Vec<(String, f64)>,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 { v[m] } else { 0.5 * (v[m - 1] + v[m]) }
}

impl BenchReport {
    fn from_frames(dev: &Device, since: Counts, gaussians: u64, width: u32, height: u32, frames: &[StageTimes], walls: Vec<f64>) -> BenchReport {
        let names: Vec<String> = frames.first().map(|f| f.0.iter().map(|(n, _)| n.clone()).collect()).unwrap_or_default();
        let stages_ms = names.iter().map(|n| (n.clone(), median(frames.iter().map(|f| f.get(n).unwrap_or(0.0)).collect()))).collect();
        let total_ms = median(frames.iter().map(|f| f.total()).collect());
        let now = dev.counts();
        let per = frames.len().max(1) as f64;
        BenchReport {
            device: dev.info().name.clone(),
            driver: dev.info().driver.clone(),
            gaussians,
            width,
            height,
            frames: frames.len() as u32,
            stages_ms,
            total_ms,
            fps: if total_ms > 0.0 { 1000.0 / total_ms } else { 0.0 },
            wall_ms: median(walls),
            submits: (now.submits - since.submits) as f64 / per,
            barriers: (now.barriers - since.barriers) as f64 / per,
            commands: (now.commands - since.commands) as f64 / per,
            work: Vec::new(),
        }
    }

    /// Adds the rasterizer's work from a timed frame's forward: its tile intersections, its
    /// (pixel, list entry) evaluations (`Forward::evaluations`: the forward's until each
    /// pixel's transmittance ran out, the backward's up to each pixel's last blended entry)
    /// and each stage's median time per evaluation.
    fn with_raster_work(mut self, fwd: &crate::Forward) -> Result<BenchReport> {
        let (ef, eb) = fwd.evaluations()?;
        self.work.push(("intersections".into(), fwd.stats.n_isects as f64));
        self.work.push(("evaluations_fwd".into(), ef as f64));
        self.work.push(("evaluations_bwd".into(), eb as f64));
        for (stage, evals) in [("rasterize_fwd", ef), ("rasterize_bwd", eb)] {
            if let Some(ms) = self.stage_ms(stage) {
                self.work.push((format!("{stage}_ns_per_evaluation"), if evals > 0 { ms * 1e6 / evals as f64 } else { 0.0 }));
            }
        }
        Ok(self)
    }

    /// Median milliseconds of stage `name` with its kernels' stages ("name.kernel", under
    /// PERSONA_KERNEL_STAGES); None when the report has neither.
    pub fn stage_ms(&self, name: &str) -> Option<f64> {
        let mut found = None;
        for (n, t) in &self.stages_ms {
            if in_stage(n, name) {
                *found.get_or_insert(0.0) += t;
            }
        }
        found
    }

    /// One JSON object: device, gaussians, width, height, frames, stages_ms, total_ms, fps.
    pub fn to_json(&self) -> String {
        let stages: Vec<String> = self.stages_ms.iter().map(|(n, t)| format!("{}: {t:.4}", json_str(n))).collect();
        let work: Vec<String> = self.work.iter().map(|(n, v)| format!("{}: {v:.4}", json_str(n))).collect();
        format!(
            "{{\"device\": {}, \"driver\": {}, \"gaussians\": {}, \"width\": {}, \"height\": {}, \"frames\": {}, \"stages_ms\": {{{}}}, \"total_ms\": {:.4}, \"fps\": {:.3}, \"wall_ms\": {:.4}, \"submits\": {:.2}, \"barriers\": {:.2}, \"commands\": {:.2}, \"work\": {{{}}}}}",
            json_str(&self.device),
            json_str(&self.driver),
            self.gaussians,
            self.width,
            self.height,
            self.frames,
            stages.join(", "),
            self.total_ms,
            self.fps,
            self.wall_ms,
            self.submits,
            self.barriers,
            self.commands,
            work.join(", ")
        )
    }

    /// A table for people.
    pub fn to_table(&self) -> String {
        let mut s = format!("device: {} ({})\n{} Gaussians, {}x{}, median of {} frames\n", self.device, self.driver, self.gaussians, self.width, self.height, self.frames);
        for (n, t) in &self.stages_ms {
            s += &format!("  {n:<16} {t:>9.3} ms\n");
        }
        s += &format!("  {:<16} {:>9.3} ms  ({:.1} FPS; wall clock {:.3} ms)\n", "total", self.total_ms, self.fps, self.wall_ms);
        s += &format!("  per frame: {:.1} submits, {:.1} barriers, {:.1} commands\n", self.submits, self.barriers, self.commands);
        for (n, v) in &self.work {
            s += &format!("  {n}: {}\n", if v.fract() == 0.0 { format!("{v:.0}") } else { format!("{v:.3}") });
        }
        s
    }
}

/// Whether a timed stage `n` is stage `name` or, under PERSONA_KERNEL_STAGES, one of its
/// dispatches ("name.kernel", or "048.name.kernel" under PERSONA_KERNEL_STAGES=each).
fn in_stage(n: &str, name: &str) -> bool {
    let n = match n.split_once('.') {
        Some((num, rest)) if !num.is_empty() && num.bytes().all(|b| b.is_ascii_digit()) => rest,
        _ => n,
    };
    n == name || n.strip_prefix(name).is_some_and(|k| k.starts_with('.'))
}

fn json_str(s: &str) -> String {
    let mut o = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => o += "\\\"",
            '\\' => o += "\\\\",
            c if (c as u32) < 0x20 => o += &format!("\\u{:04x}", c as u32),
            c => o.push(c),
        }
    }
    o + "\""
}

/// Renders the body-shaped cloud: `warmup` untimed frames, then `frames` timed ones.
pub fn bench_splat(dev: &Device, gaussians: usize, width: u32, height: u32, frames: u32, warmup: u32) -> Result<BenchReport> {
    crate::passes::render::check_gaussians(dev, gaussians, 3)?;
    let cloud = body_cloud(gaussians, 1);
    bench_scene(dev, &cloud, &Camera::framing(width, height), &RenderSettings::persona(3), frames, warmup)
}

/// Renders given Gaussians with a given camera (a peer renderer's scene): `warmup` untimed
/// frames, then `frames` timed ones.
pub fn bench_scene(dev: &Device, cloud: &crate::scene::Gaussians, cam: &Camera, settings: &RenderSettings, frames: u32, warmup: u32) -> Result<BenchReport> {
    let (gaussians, width, height) = (cloud.len(), cam.width, cam.height);
    let g = GpuGaussians::upload(dev, cloud)?;
    let mut r = Renderer::new(dev)?;
    for _ in 0..warmup {
        r.render(&g, cam, settings, false)?;
    }
    let mut times = Vec::new();
    let mut walls = Vec::new();
    let c0 = dev.counts();
    let mut last = None;
    for _ in 0..frames {
        let t0 = std::time::Instant::now();
        let st = r.render(&g, cam, settings, true)?;
        walls.push(t0.elapsed().as_secs_f64() * 1e3);
        times.push(st.stats.stages.clone());
        last = Some(st);
    }
    let report = BenchReport::from_frames(dev, c0, gaussians as u64, width, height, &times, walls);
    match last {
        Some(f) => report.with_raster_work(&f),
        None => Ok(report),
    }
}

/// One training step on the body-shaped cloud: activation, forward, L1 + SSIM loss, backward,
/// Adam, against a target rendered from the same cloud with other colours.
pub fn bench_train_step(dev: &Device, gaussians: usize, width: u32, height: u32, frames: u32, deterministic: bool) -> Result<BenchReport> {
    use crate::training::fit::{FitConfig, Fitter};
    crate::passes::render::check_gaussians(dev, gaussians, 3)?;
    let cloud = body_cloud(gaussians, 1);
    let cam = Camera::framing(width, height);
    let settings = RenderSettings::persona(3);
    let mut shifted = cloud.clone();
    for c in shifted.features.iter_mut() {
        *c = 0.15 + 0.7 * *c;
    }
    let mut r = Renderer::new(dev)?;
    let target = r.render(&GpuGaussians::upload(dev, &shifted)?, &cam, &settings, false)?.images()?.features;
    let cfg = FitConfig { gaussians, steps: frames + 2, deterministic, ..Default::default() };
    let mut fit = Fitter::from_scene(dev, &cloud, cam, settings, &target, &cfg)?;
    for _ in 0..2 {
        fit.step()?;
    }
    let mut times = Vec::new();
    let mut walls = Vec::new();
    let c0 = dev.counts();
    for _ in 0..frames {
        let t0 = std::time::Instant::now();
        let (_, st) = fit.step_timed(true)?;
        walls.push(t0.elapsed().as_secs_f64() * 1e3);
        times.push(st);
    }
    Ok(BenchReport::from_frames(dev, c0, gaussians as u64, width, height, &times, walls))
}

/// One untimed recording, then `frames` timed ones, each filled by `record(rec, index)` and
/// submitted alone; the report of the timed ones.
fn timed_recordings(dev: &Device, frames: u32, width: u32, height: u32, mut record: impl FnMut(&mut crate::device::Recorder, u32) -> Result<()>) -> Result<BenchReport> {
    let mut times = Vec::new();
    let mut walls = Vec::new();
    let mut c0 = dev.counts();
    for i in 0..=frames {
        if i == 1 {
            c0 = dev.counts();
        }
        let mut rec = dev.recorder()?.with_timestamps()?;
        record(&mut rec, i)?;
        let t0 = std::time::Instant::now();
        let st = rec.submit()?;
        if i > 0 {
            walls.push(t0.elapsed().as_secs_f64() * 1e3);
            times.push(st);
        }
    }
    Ok(BenchReport::from_frames(dev, c0, 0, width, height, &times, walls))
}

/// The device's measured floating-point ceiling: `peak_fma` over enough invocations to fill
/// it. Returns the report and GFLOP/s.
pub fn bench_ceiling(dev: &Device, frames: u32) -> Result<(BenchReport, f64)> {
    use persona_kernels::PeakFmaPush;
    let invocations: u64 = 64 * 1024;
    // 96 flops a round (`peak_fma`).
    let rounds = 1365u32;
    let out = Buffer::new(dev, "ceiling.out", invocations * 4)?;
    let r = timed_recordings(dev, frames, 0, 0, |rec, i| {
        rec.stage("peak_fma");
        rec.dispatch(&PeakFmaPush { out_: out.gpu(), rounds, seed: 1.0 + i as f32 }, invocations)
    })?;
    let flops = invocations as f64 * rounds as f64 * 96.0;
    let gflops = flops / (r.total_ms * 1e-3) / 1e9;
    Ok((r, gflops))
}

/// A whole avatar frame: forward kinematics (CPU, reported as the `fk` stage), skinning,
/// normals and the render of the procedural avatar dancing, framed like `bench splat`; with
/// `deform`, the deformation network too. Returns the report and, with `deform`, the
/// network's GFLOP/s.
pub fn bench_frame(dev: &Device, width: u32, height: u32, frames: u32, deform: bool) -> Result<(BenchReport, Option<f64>)> {
    use crate::animation::builtin::builtin;
    use crate::animation::player::Player;
    use crate::avatar::Avatar;
    use crate::body::procedural::procedural_body;
    let body = procedural_body();
    let avatar = Avatar::build(&body.model, &body.parts, &[])?;
    let n = avatar.n as u64;
    // A trained-looking network: the output layer is not zero (a new one's is, and is skipped).
    let learn = deform.then(|| {
        let mut l = avatar.initial_learnables(Default::default(), 1);
        if let Some((w, _)) = l.net.layers.last_mut() {
            w.iter_mut().enumerate().for_each(|(i, x)| *x = ((i * 7919) % 17) as f32 * 1e-3 - 8e-3);
        }
        l
    });
    let mut player = Player::with_learnables(dev, avatar, learn.as_ref(), [1.0, 1.0, 1.0])?;
    player.with_normals = true;
    let motion = builtin("dance", (frames + 3) as usize).expect("dance");
    let cam = Camera::framing(width, height);
    let mut times = Vec::new();
    let mut walls = Vec::new();
    let mut c0 = dev.counts();
    let mut last = None;
    for (i, f) in motion.frames.iter().enumerate() {
        if i == 3 {
            c0 = dev.counts();
        }
        let t0 = std::time::Instant::now();
        let (stats, fk_ms) = player.render(f, &cam, i >= 3)?;
        if i >= 3 {
            walls.push(t0.elapsed().as_secs_f64() * 1e3);
            let mut st = StageTimes(vec![("fk".into(), fk_ms)]);
            st.0.extend(stats.stats.stages.0.clone());
            times.push(st);
            last = Some(stats);
        }
    }
    let mut r = BenchReport::from_frames(dev, c0, n, width, height, &times, walls);
    if let Some(f) = &last {
        r = r.with_raster_work(f)?;
    }
    if let Some(net) = player.network() {
        r.work.push(("network_half_precision".into(), net.half_precision() as u32 as f64));
    }
    let net_ms: f64 = r.stages_ms.iter().filter(|(s, _)| crate::passes::deform::FRAME_STAGES.contains(&s.as_str())).map(|(_, ms)| ms).sum();
    let gflops = player.network().filter(|_| net_ms > 0.0).map(|net| net.frame_flops(n) / (net_ms * 1e-3) / 1e9);
    Ok((r, gflops))
}

/// Sorts `keys` random 32-bit keys with values, `frames` times after one warm-up.
pub fn bench_sort(dev: &Device, keys: u32, bits: u32, frames: u32) -> Result<BenchReport> {
    let mut rng = crate::math::Rng::new(0x2545_F491_4F6C_DD1D);
    let data: Vec<u32> = (0..keys)
        .map(|_| {
            let v = (rng.next_u64() >> 32) as u32;
            if bits >= 32 { v } else { v & ((1 << bits) - 1) }
        })
        .collect();
    let src = Buffer::from_slice(dev, "bench.keys_src", &data)?;
    let kb = Buffer::new(dev, "bench.keys", keys as u64 * 4)?;
    let vb = Buffer::new(dev, "bench.vals", keys as u64 * 4)?;
    let nb = Buffer::from_slice(dev, "bench.count", &[keys])?;
    let sort = RadixSort::new(dev, "sort", keys)?;
    let mut times = Vec::new();
    let mut walls = Vec::new();
    let mut c0 = dev.counts();
    for i in 0..=frames {
        if i == 1 {
            c0 = dev.counts();
        }
        let mut rec = dev.recorder()?.with_timestamps()?;
        rec.copy(&src, 0, &kb, 0, keys as u64 * 4);
        rec.stage("sort");
        sort.record(&mut rec, &kb, &vb, &nb, bits)?;
        let t0 = std::time::Instant::now();
        let st = rec.submit()?;
        if i > 0 {
            walls.push(t0.elapsed().as_secs_f64() * 1e3);
            // The copy is not timed.
            times.push(StageTimes(st.0.into_iter().filter(|(n, _)| in_stage(n, "sort")).collect()));
        }
    }
    Ok(BenchReport::from_frames(dev, c0, keys as u64, 0, 0, &times, walls))
}

/// LPIPS forward (both images) and backward (to the rendered image) at `width x height`:
/// the report and the nominal GFLOP of the convolutions forward and backward (2 per
/// multiply-add), so a stage's time can be held against `bench ceiling`.
pub fn bench_lpips(dev: &Device, weights: &crate::passes::lpips::LpipsWeights, width: u32, height: u32, frames: u32) -> Result<(BenchReport, f64, f64)> {
    use crate::kernels::ImageView;
    let lp = crate::passes::lpips::Lpips::new(dev, weights, width, height)?;
    let px = (width * height) as usize;
    let mut rng = crate::math::Rng::new(3);
    let a: Vec<f32> = (0..3 * px).map(|_| rng.f64() as f32).collect();
    let b: Vec<f32> = a.iter().map(|&x| (x + 0.2 * rng.symmetric(1.0) as f32).clamp(0.0, 1.0)).collect();
    let (img, target) = (Buffer::from_slice(dev, "bench.a", &a)?, Buffer::from_slice(dev, "bench.b", &b)?);
    let v = Buffer::new(dev, "bench.v_a", 3 * px as u64 * 4)?;
    let view = ImageView { stride: 3, offset: 0, channels: 3, pixels: width * height };
    let r = timed_recordings(dev, frames, width, height, |rec, _| lp.record(rec, &img, view, &target, Some((&v, 1.0))))?;
    let (fwd, bwd) = lp.macs();
    Ok((r, 2.0 * fwd as f64 / 1e9, 2.0 * bwd as f64 / 1e9))
}

/// One avatar training step (`training::avatar`) on the procedural avatar (about 152,000
/// Gaussians) at `width x height`: the base render (colour, normal, segmentation, depth), with
/// `deform` the refined render through the network too, every loss but LPIPS (image, mask,
/// depth, normal, segmentation), backward, pose refinement, Adam. The target is the same
/// avatar with other colours, posed from the dance. A generated frame (the auxiliary colour's
/// loss), or with `photo` the photo (the seam map, the seam and albedo terms, `face_geo` and the
/// 256x256 face patch's terms; its albedo is the target's colours).
pub fn bench_avatar_step(dev: &Device, width: u32, height: u32, frames: u32, deform: bool, photo: bool) -> Result<BenchReport> {
    use crate::animation::builtin::builtin;
    use crate::avatar::Avatar;
    use crate::body::procedural::procedural_body;
    use crate::data::maps::{render_camera, MapRenderer};
    use crate::data::subject::FrameInfo;
    use crate::data::SmplxFrame;
    use crate::training::avatar::{AvatarTrainer, TrainConfig};
    let body = procedural_body();
    let avatar = Avatar::build(&body.model, &body.parts, &[])?;
    let n = avatar.n as u64;
    let learn = avatar.initial_learnables(Default::default(), 1);
    let mut target = learn.clone();
    target.color_logits.iter_mut().enumerate().for_each(|(i, x)| *x = 0.5 * *x + ((i % 3) as f32 - 1.0));
    let cam = Camera::framing(width, height);
    let world = builtin("dance", 8).expect("dance").frames[3].clone();
    let pose = crate::data::synth::to_camera_space(&world, &cam, avatar.rest_joints[0]);
    let mut renderer = MapRenderer::new(dev, avatar.clone(), Some(&target), [1.0, 1.0, 1.0])?;
    let maps = renderer.render(&pose, &render_camera(&cam))?;
    let mut data = maps.frame_data(&maps.rgb);
    if photo {
        data.albedo = Some(maps.rgb.clone());
        data.face = Some(crate::data::synth::face_patch(&mut renderer, &pose, &cam)?);
    }
    let frame = FrameInfo { id: 0, width, height, camera: cam, smplx: SmplxFrame { pose } };
    let split = if photo { "captured" } else { "generated_0" };
    let cfg = TrainConfig { deform, steps: Some(frames + 2), ..Default::default() };
    let mut t = AvatarTrainer::new(dev, avatar, learn, &cfg, frames + 2, None)?;
    for _ in 0..2 {
        t.step(split, &frame, &data, false)?;
    }
    let mut times = Vec::new();
    let mut walls = Vec::new();
    let c0 = dev.counts();
    for _ in 0..frames {
        let t0 = std::time::Instant::now();
        let (_, st) = t.step(split, &frame, &data, true)?;
        walls.push(t0.elapsed().as_secs_f64() * 1e3);
        times.push(st);
    }
    Ok(BenchReport::from_frames(dev, c0, n, width, height, &times, walls))
}

/// The deformation network alone on `gaussians` points (the default network, a non-zero output
/// layer, every dominant joint but 0): the forward (`record_triplane`, `record_frame`) or, with
/// `backward`, its backward (the batched path, with `deterministic` its ordered triplane
/// gradient, or with `plain` the first per-parameter-atomics kernel). Returns the report and
/// the GFLOP one frame does.
pub fn bench_deform(dev: &Device, gaussians: usize, frames: u32, backward: bool, plain: bool, deterministic: bool) -> Result<(BenchReport, f64)> {
    use crate::avatar::network::{init_network, DeformConfig};
    use crate::body::procedural::procedural_body;
    use crate::passes::deform::GpuDeformNet;
    let mut net = init_network(DeformConfig::default(), 1);
    if let Some((w, _)) = net.layers.last_mut() {
        w.iter_mut().enumerate().for_each(|(i, x)| *x = ((i * 7919) % 17) as f64 * 1e-3 - 8e-3);
    }
    let n = gaussians as u32;
    let mut rng = crate::math::Rng::new(7);
    let points: Vec<f32> = (0..3 * gaussians).map(|_| rng.f64() as f32 * 2.0 - 1.0).collect();
    let dominant: Vec<u32> = (0..n).map(|i| 1 + i % 21).collect();
    let g_offset: Vec<f32> = (0..3 * gaussians).map(|_| rng.f64() as f32 - 0.5).collect();
    let ring = crate::avatar::ring_masks(&procedural_body().model.parents);
    // The forward as a frame runs it (half precision on a GPU with 16-bit floats); the
    // backward is training's, f32.
    let half = !backward && crate::passes::deform::frame_half_precision(dev);
    let g = GpuDeformNet::upload(dev, &net, &ring)?.with_half_precision(dev, half)?;
    g.set_pose(dev, &vec![0.1; 126])?;
    let pb = Buffer::from_slice(dev, "bench.points", &points)?;
    let db = Buffer::from_slice(dev, "bench.dominant", &dominant)?;
    let gb = Buffer::from_slice(dev, "bench.g_offset", &g_offset)?;
    let h_tri = Buffer::new(dev, "bench.h_tri", gaussians as u64 * g.hidden as u64 * 4)?;
    let offsets = Buffer::new(dev, "bench.offsets", gaussians as u64 * 12)?;
    let grads = match (backward, deterministic) {
        (false, _) => None,
        (true, false) => Some(g.gradients(dev, n)?),
        (true, true) => Some(g.deterministic_gradients(dev, n)?),
    };
    let scratch = if backward && plain { Some(g.plain_scratch(dev, n)?) } else { None };
    let mut times = Vec::new();
    let mut walls = Vec::new();
    let mut c0 = dev.counts();
    for i in 0..frames + 1 {
        if i == 1 {
            c0 = dev.counts();
        }
        let t0 = std::time::Instant::now();
        let mut rec = dev.recorder()?.with_timestamps()?;
        match (&grads, &scratch) {
            (Some(gr), Some(s)) => g.record_backward_plain(&mut rec, &pb, &db, &gb, gr, s, dev.info().float_atomics)?,
            (Some(gr), None) => g.record_backward(&mut rec, &pb, &db, &gb, gr, dev.info().float_atomics)?,
            _ => {
                g.record_triplane(&mut rec, &pb, &h_tri, n)?;
                g.record_frame(&mut rec, &h_tri, &db, &offsets, n)?;
            }
        }
        let st = rec.submit()?;
        if i >= 1 {
            walls.push(t0.elapsed().as_secs_f64() * 1e3);
            times.push(st);
        }
    }
    let mut r = BenchReport::from_frames(dev, c0, gaussians as u64, 0, 0, &times, walls);
    r.work.push(("network_half_precision".into(), half as u32 as f64));
    let flops = if backward { g.backward_flops(gaussians as u64) } else { g.frame_flops(gaussians as u64) + 2.0 * (3 * g.channels * g.hidden) as f64 * gaussians as f64 };
    Ok((r, flops / 1e9))
}

#[cfg(test)]
mod tests {
    use super::in_stage;

    #[test]
    fn a_stage_holds_its_kernels_in_both_namings() {
        assert!(in_stage("sort", "sort"));
        assert!(in_stage("sort.sort_count_serial", "sort"));
        assert!(in_stage("012.sort.sort_count_serial", "sort"));
        assert!(!in_stage("sort_tiles.sort_count_serial", "sort"));
        assert!(!in_stage("012.sort_tiles.sort_count_serial", "sort"));
        assert!(!in_stage("loss", "sort"));
    }
}
