//! The recording model: barriers from the access kernels declare, buffers kept alive by the
//! recording until its fence, and frames in flight that render exactly what one-at-a-time
//! frames render.
use persona_engine::animation::builtin::builtin;
use persona_engine::animation::player::Player;
use persona_engine::avatar::Avatar;
use persona_engine::body::procedural::procedural_body;
use persona_engine::kernels::ActivateFwdPush;
use persona_engine::Camera;
use persona_engine::Buffer;
use persona_tests::{assert_clean, device};

#[test]
fn barriers_come_only_from_hazards_the_kernels_declare() {
    let dev = device();
    let x: Vec<f32> = (0..1000).map(|i| i as f32 * 1e-3).collect();
    let a = Buffer::from_slice(&dev, "a", &x).unwrap();
    let c = Buffer::from_slice(&dev, "c", &x).unwrap();
    let (b, d, e) = (Buffer::new(&dev, "b", 4000).unwrap(), Buffer::new(&dev, "d", 4000).unwrap(), Buffer::new(&dev, "e", 4000).unwrap());
    let exp = |raw: &Buffer, out: &Buffer| ActivateFwdPush { raw: raw.gpu(), out_: out.gpu(), n: 1000, mode: 0 };
    let mut rec = dev.recorder().unwrap();
    rec.dispatch(&exp(&a, &b), 1000u32).unwrap();
    rec.dispatch(&exp(&c, &d), 1000u32).unwrap();
    assert_eq!(rec.barriers(), 0, "independent dispatches need no barrier");
    rec.dispatch(&exp(&b, &e), 1000u32).unwrap();
    assert_eq!(rec.barriers(), 1, "reading what an earlier dispatch wrote needs one");
    rec.dispatch(&exp(&a, &d), 1000u32).unwrap();
    assert_eq!(rec.barriers(), 1, "d was last written before the barrier and not read since");
    rec.fill(&b, 0);
    assert_eq!(rec.barriers(), 2, "overwriting what a dispatch since the barrier read needs one");
    rec.submit().unwrap();
    let got: Vec<f32> = e.read_vec(&dev, 1000).unwrap();
    let want: Vec<f32> = x.iter().map(|v| v.exp().exp()).collect();
    assert!(got.iter().zip(&want).all(|(g, w)| (g - w).abs() <= 1e-5 * w), "exp(exp(x)) through the chain");
    assert!(b.read_vec::<u32>(&dev, 1000).unwrap().iter().all(|&v| v == 0));
    assert_clean(&dev);
}

#[test]
fn a_recording_keeps_the_buffers_it_uses_alive() {
    let dev = device();
    let out = Buffer::new(&dev, "out", 4 * 4096).unwrap();
    let mut rec = dev.recorder().unwrap();
    {
        let raw = Buffer::from_slice(&dev, "raw", &vec![0.0f32; 4096]).unwrap();
        rec.dispatch(&ActivateFwdPush { raw: raw.gpu(), out_: out.gpu(), n: 4096, mode: 1 }, 4096u32).unwrap();
        // `raw` is dropped here by its owner; the recording still holds it.
    }
    rec.submit().unwrap();
    assert!(out.read_vec::<f32>(&dev, 4096).unwrap().iter().all(|&v| v == 0.5), "sigmoid(0)");
    assert_clean(&dev);
}

#[test]
fn frames_in_flight_render_what_single_frames_render() {
    let dev = device();
    let body = procedural_body();
    let motion = builtin("dance", 4).unwrap();
    let cam = Camera::framing(96, 80);
    let mut single = Player::new(&dev, Avatar::build(&body.model, &body.parts, &[]).unwrap(), [1.0, 1.0, 1.0]).unwrap();
    let want: Vec<Vec<f32>> = motion.frames.iter().map(|f| single.render(f, &cam, false).unwrap().0.images().unwrap().features).collect();

    let mut player = Player::new(&dev, Avatar::build(&body.model, &body.parts, &[]).unwrap(), [1.0, 1.0, 1.0]).unwrap();
    player.set_frames_in_flight(2);
    // The first frame grows the intersection buffers (its first recording overflows); count
    // from a warm player.
    player.render(&motion.frames[0], &cam, false).unwrap();
    let before = dev.counts();
    let mut pending = vec![player.submit(&motion.frames[0], &cam, false).unwrap()];
    let mut got = Vec::new();
    for i in 0..motion.frames.len() {
        if i + 1 < motion.frames.len() {
            // Recorded and submitted while frame i may still run.
            pending.push(player.submit(&motion.frames[i + 1], &cam, false).unwrap());
        }
        let (fwd, _) = pending.remove(0).wait(&mut player).unwrap();
        got.push(fwd.images().unwrap().features);
    }
    let after = dev.counts();
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert!(g.iter().zip(w).all(|(a, b)| a.to_bits() == b.to_bits()), "frame {i} differs");
    }
    assert!(want[0] != want[3], "the frames show different poses");
    // One fence per frame (mapped memory here; devices without it add no staging submits
    // either, since the constants travel in the command stream).
    assert_eq!(after.submits - before.submits, motion.frames.len() as u64, "{before:?} -> {after:?}");
    assert!(after.barriers - before.barriers < after.commands - before.commands);
    assert_clean(&dev);
}
