//! The trainer's state on disk and back: the optimiser's values and moments and the refined
//! poses (bit-exact, for `--resume`), and the learnables as an avatar file holds them.
use super::{AvatarTrainer, ExprOptimizer};
use crate::avatar::file::Learnables;
use crate::body::pose::{PoseOptimizer, PoseParams, POSE_VALUES};
use crate::{Error, Result};

/// How a checkpoint holds the triplane's optimiser state (`passes::deform::texel_major`).
const TRIPLANE_LAYOUT: &str = "texel-major [3,R,R,C]";

impl AvatarTrainer {
    /// Writes the optimiser's state (values, moments, step) to `path` atomically, for `resume`.
    pub fn save_state(&self, path: &std::path::Path, total_steps: u32) -> Result<()> {
        let mut st = crate::io::safetensors::SafeTensors::default();
        for (name, p, m, v) in self.adam.state()? {
            for (suffix, x) in [("param", p), ("m", m), ("v", v)] {
                st.insert(&format!("{name}.{suffix}"), &[x.len()], x);
            }
        }
        // The weights in use since the last reskin (a function of the offsets back then).
        crate::avatar::file::Skinning::of(&self.avatar).insert(&mut st, &[self.avatar.skin_weights.len()]);
        st.metadata.insert("format".into(), "persona-train-state".into());
        // The optimiser's triplane values and moments are the kernels' layout, not the file's.
        st.metadata.insert("triplane_layout".into(), TRIPLANE_LAYOUT.into());
        st.metadata.insert("step".into(), self.adam.steps().to_string());
        st.metadata.insert("total_steps".into(), total_steps.to_string());
        st.metadata.insert("seed".into(), self.cfg.seed.to_string());
        let poses = self.poses.iter().map(|(k, p)| (k, AdamState { values: &p.pose.values, m: &p.m, v: &p.v, steps: p.steps }));
        st.metadata.insert("poses".into(), states_json(poses));
        let exprs = self.exprs.iter().map(|(k, e)| (k, AdamState { values: &e.values, m: &e.m, v: &e.v, steps: e.steps }));
        st.metadata.insert("expressions".into(), states_json(exprs));
        st.write(path)
    }

    /// Continues from `save_state`'s file; returns the steps already taken. The checkpoint
    /// must come from a run with the same step count and seed (the frame order depends on
    /// both).
    pub fn resume(&mut self, path: &std::path::Path, total_steps: u32) -> Result<u32> {
        let file = path.display().to_string();
        let st = crate::io::safetensors::SafeTensors::read(path)?;
        let meta = |k: &str| st.metadata.get(k).cloned().ok_or_else(|| Error::input(&file, format!("__metadata__.{k}"), "missing"));
        if meta("format")? != "persona-train-state" {
            return Err(Error::input(&file, "__metadata__.format", "expected persona-train-state"));
        }
        for (k, want) in [("total_steps", total_steps.to_string()), ("seed", self.cfg.seed.to_string())] {
            let got = meta(k)?;
            if got != want {
                return Err(Error::input(&file, format!("__metadata__.{k}"), format!("the checkpoint's run had {got}, this one {want}: resume with the same settings")));
            }
        }
        let step: u32 = meta("step")?.parse().map_err(|_| Error::input(&file, "__metadata__.step", "expected a step count"))?;
        if self.adam.groups().iter().any(|g| g.config.name == "triplane") && st.metadata.get("triplane_layout").map(String::as_str) != Some(TRIPLANE_LAYOUT) {
            return Err(Error::input(&file, "__metadata__.triplane_layout", format!("expected {TRIPLANE_LAYOUT} (a checkpoint from an older persona holds the triplane channel-major): train again without --resume")));
        }
        let mut state = Vec::new();
        for g in self.adam.groups() {
            let name = &g.config.name;
            let get = |s: &str| st.get(&file, &format!("{name}.{s}"), &[g.n as usize]).map(|x| x.to_vec());
            state.push((name.clone(), get("param")?, get("m")?, get("v")?));
        }
        self.adam.restore(step, &state)?;
        // Checkpoints from before weights were recomputed have none: the initial ones then.
        let len = self.avatar.skin_weights.len();
        if let Some(sk) = crate::avatar::file::Skinning::read(&st, &file, self.avatar.n, &[len])? {
            sk.apply(&mut self.avatar);
            self.upload_skin()?;
        }
        self.poses.clear();
        for (k, values, m, v, steps) in read_states(&file, &st.metadata, "poses", POSE_VALUES)? {
            let mut o = PoseOptimizer::new(PoseParams { values }, self.cfg.lr_pose, self.cfg.lr_hands);
            (o.m, o.v, o.steps) = (m, v, steps);
            self.poses.insert(k, o);
        }
        self.exprs.clear();
        for (k, values, m, v, steps) in read_states(&file, &st.metadata, "expressions", self.avatar.expression.count)? {
            self.exprs.insert(k, ExprOptimizer { values, m, v, steps });
        }
        Ok(step)
    }

    /// The learnables now (the network and the other tensors as they started).
    pub fn learnables(&self) -> Result<Learnables> {
        let mut l = self.learn.clone();
        let n = self.avatar.n;
        l.mean_offsets = self.adam.group("mean_offsets").param.read_vec(&self.dev, 3 * n)?;
        l.log_scales = self.adam.group("log_scales").param.read_vec(&self.dev, n)?;
        l.color_logits = self.adam.group("color_logits").param.read_vec(&self.dev, 3 * n)?;
        l.skinning = self.skin_field.as_ref().map(|_| crate::avatar::file::Skinning::of(&self.avatar));
        if self.cfg.geometry {
            let seg: Vec<f32> = self.adam.group("seg_logits").param.read_vec(&self.dev, 3 * n)?;
            l.seg_colors = seg.iter().map(|&x| crate::math::sigmoid(x)).collect();
            l.rgb_aux_logits = self.adam.group("rgb_aux_logits").param.read_vec(&self.dev, 3 * n)?;
        }
        if self.refined.is_some() {
            let g = self.adam.group("network");
            let flat: Vec<f32> = g.param.read_vec(&self.dev, g.n as usize)?;
            let mut at = 0;
            let mut take = |len: usize| {
                let v = flat[at..at + len].to_vec();
                at += len;
                v
            };
            for (w, b) in l.net.layers.iter_mut() {
                *w = take(w.len());
                *b = take(b.len());
            }
            for (gm, bt) in l.net.norms.iter_mut() {
                *gm = take(gm.len());
                *bt = take(bt.len());
            }
            let t = self.adam.group("triplane");
            let (c, r) = (l.net.config.channels, l.net.config.res);
            l.net.triplane = crate::passes::deform::channel_major(&t.param.read_vec::<f32>(&self.dev, t.n as usize)?, c, r);
        }
        Ok(l)
    }
}

/// One CPU-side Adam state (a frame's pose or expression) as a checkpoint holds it.
struct AdamState<'a> {
    values: &'a [f64],
    m: &'a [f64],
    v: &'a [f64],
    steps: u32,
}

/// Per-frame states as a JSON object, f64 exactly: each value's bits in hex.
fn states_json<'a>(states: impl Iterator<Item = (&'a String, AdamState<'a>)>) -> String {
    let hex = |v: &[f64]| v.iter().map(|x| format!("{:016x}", x.to_bits())).collect::<Vec<_>>();
    let map: serde_json::Map<String, serde_json::Value> =
        states.map(|(k, s)| (k.clone(), serde_json::json!({ "values": hex(s.values), "m": hex(s.m), "v": hex(s.v), "steps": s.steps }))).collect();
    serde_json::Value::Object(map).to_string()
}

/// `states_json`'s states back from metadata entry `key` (none when it is absent): per frame,
/// `len` values, moments and the step count; anything else is an error naming the frame.
#[allow(clippy::type_complexity)]
fn read_states(file: &str, meta: &std::collections::BTreeMap<String, String>, key: &str, len: usize) -> Result<Vec<(String, Vec<f64>, Vec<f64>, Vec<f64>, u32)>> {
    let Some(text) = meta.get(key) else { return Ok(Vec::new()) };
    let bad = |k: &str| Error::input(file, format!("__metadata__.{key}.{k}"), format!("expected {len} hex f64 values and a step count"));
    let v: serde_json::Value = serde_json::from_str(text).map_err(|_| bad(""))?;
    let mut out = Vec::new();
    for (k, p) in v.as_object().ok_or_else(|| bad(""))? {
        let vals = |f: &str| -> Result<Vec<f64>> {
            let a = p.get(f).and_then(|a| a.as_array()).filter(|a| a.len() == len).ok_or_else(|| bad(k))?;
            a.iter().map(|x| x.as_str().and_then(|s| u64::from_str_radix(s, 16).ok()).map(f64::from_bits).ok_or_else(|| bad(k))).collect()
        };
        let steps = p.get("steps").and_then(|s| s.as_u64()).and_then(|s| u32::try_from(s).ok()).ok_or_else(|| bad(k))?;
        out.push((k.clone(), vals("values")?, vals("m")?, vals("v")?, steps));
    }
    Ok(out)
}
