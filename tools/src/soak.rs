//! `persona bench soak`: many frames of `animate` (pose, network, render, read back, PNG
//! encode) at a small size, watching the process's resident memory and the device's buffers
//! for growth after warm-up. Leaks show up here long before a user's hour-long session.
use anyhow::Result;
use persona_engine::animation::builtin::builtin;
use persona_engine::animation::player::Player;
use persona_engine::animation::CameraPath;
use persona_engine::device::MemoryUse;
use persona_engine::Device;
use std::io::Write;

/// Resident memory of this process in bytes (`VmRSS` of /proc/self/status; 0 where unknown).
fn rss_bytes() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status.lines().find_map(|l| l.strip_prefix("VmRSS:")).and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok()).map_or(0, |kb| kb * 1024)
}

struct Sample {
    frame: usize,
    rss: u64,
    mem: MemoryUse,
    ms_per_frame: f64,
}

/// Resident memory may wander by allocator noise; more than this after warm-up is growth.
const RSS_SLACK: u64 = 16 << 20;

pub fn run(dev: &Device, frames: usize, width: u32, height: u32, json: bool) -> Result<()> {
    anyhow::ensure!(frames >= 20 && width > 0 && height > 0, "--frames at least 20, width and height positive");
    let body = persona_engine::body::procedural::procedural_body();
    let avatar = persona_engine::avatar::Avatar::build(&body.model, &body.parts, &[])?;
    let learn = avatar.initial_learnables(Default::default(), 1);
    let motion = builtin("dance", 120).expect("built-in dance");
    let mut player = Player::with_learnables(dev, avatar, Some(&learn), [1.0, 1.0, 1.0])?;
    player.set_frames_in_flight(2);
    let gaussians = player.gpu.n;
    let warmup = (frames / 10).max(10);
    let every = (frames / 20).max(1);
    let mut samples = Vec::new();
    let (mut t, mut since) = (std::time::Instant::now(), 0usize);
    let cam = |i: usize| Player::camera(CameraPath::Orbit, width, height, i, motion.len());
    let mut pending = Some(player.submit(&motion.frames[0], &cam(0), false)?);
    for i in 0..frames {
        let next = if i + 1 < frames { Some(player.submit(&motion.frames[(i + 1) % motion.len()], &cam(i + 1), false)?) } else { None };
        let (fwd, _) = pending.take().unwrap().wait(&mut player)?;
        pending = next;
        let img = fwd.images()?;
        // What `animate` does with a frame, minus the disk.
        let _encoded = persona_engine::io::image::png_bytes(width, height, &img.features, None)?;
        if (i + 1) % every == 0 || i + 1 == warmup || i + 1 == frames {
            let ms = t.elapsed().as_secs_f64() * 1e3 / (i + 1 - since) as f64;
            samples.push(Sample { frame: i + 1, rss: rss_bytes(), mem: dev.memory(), ms_per_frame: ms });
            (t, since) = (std::time::Instant::now(), i + 1);
            if !json {
                eprint!("\rframe {}/{frames}", i + 1);
                let _ = std::io::stderr().flush();
            }
        }
    }
    if !json {
        eprintln!();
    }
    let base = samples.iter().find(|s| s.frame >= warmup).expect("a sample at warm-up");
    let after: Vec<&Sample> = samples.iter().filter(|s| s.frame >= warmup).collect();
    // The most a quantity rose above its value at warm-up.
    let growth = |of: fn(&Sample) -> u64| after.iter().map(|s| of(s)).max().unwrap_or(0).saturating_sub(of(base));
    let rss_growth = growth(|s| s.rss);
    let buffer_growth = growth(|s| s.mem.buffer_bytes);
    let reserved_growth = growth(|s| s.mem.reserved_bytes);
    let buffers_growth = growth(|s| s.mem.buffers);
    let flat = rss_growth <= RSS_SLACK && buffer_growth == 0 && reserved_growth == 0 && buffers_growth == 0;
    let mb = |b: u64| b as f64 / (1 << 20) as f64;
    if json {
        let series: Vec<String> = samples
            .iter()
            .map(|s| format!("{{\"frame\": {}, \"rss_mb\": {:.2}, \"buffers\": {}, \"buffer_mb\": {:.2}, \"reserved_mb\": {:.2}, \"ms_per_frame\": {:.3}}}", s.frame, mb(s.rss), s.mem.buffers, mb(s.mem.buffer_bytes), mb(s.mem.reserved_bytes), s.ms_per_frame))
            .collect();
        println!(
            "{{\"device\": {:?}, \"driver\": {:?}, \"gaussians\": {gaussians}, \"width\": {width}, \"height\": {height}, \"frames\": {frames}, \"warmup\": {warmup}, \"rss_growth_mb\": {:.3}, \"buffer_growth_bytes\": {buffer_growth}, \"reserved_growth_bytes\": {reserved_growth}, \"buffers_growth\": {buffers_growth}, \"flat\": {flat}, \"samples\": [{}]}}",
            dev.info().name,
            dev.info().driver,
            mb(rss_growth),
            series.join(", ")
        );
    } else {
        println!("device: {} ({})", dev.info().name, dev.info().driver);
        println!("{frames} frames of dance, {gaussians} Gaussians at {width}x{height}; warm-up {warmup} frames");
        for s in &samples {
            println!("  frame {:>6}: RSS {:>8.1} MiB, {} buffers, {:.1} MiB in buffers, {:.1} MiB reserved, {:.2} ms/frame", s.frame, mb(s.rss), s.mem.buffers, mb(s.mem.buffer_bytes), mb(s.mem.reserved_bytes), s.ms_per_frame);
        }
        println!(
            "after warm-up: RSS {:+.1} MiB (slack {} MiB), device buffers {:+} ({:+} bytes, reserved {:+} bytes): {}",
            mb(rss_growth),
            RSS_SLACK >> 20,
            buffers_growth,
            buffer_growth,
            reserved_growth,
            if flat { "flat" } else { "GROWING" }
        );
    }
    anyhow::ensure!(flat, "memory grew after warm-up (RSS {:+.1} MiB, device {:+} bytes)", mb(rss_growth), buffer_growth.max(reserved_growth));
    Ok(())
}
