//! The trainer's state on disk and back: the optimiser's values and moments and the refined
//! poses (bit-exact, for `--resume`), and the learnables as an avatar file holds them.
use super::{AvatarTrainer, ExprOptimizer};
use crate::avatar::file::Learnables;
use crate::body::pose::{PoseOptimizer, PoseParams, POSE_VALUES};
use crate::{Error, Result};

impl AvatarTrainer {
    /// Writes the optimiser's state (values, moments, step) to `path` atomically, for `resume`.
    pub fn save_state(&self, path: &std::path::Path, total_steps: u32) -> Result<()> {
        let mut st = crate::io::safetensors::SafeTensors::default();
        for (name, p, m, v) in self.adam.state()? {
            for (suffix, x) in [("param", p), ("m", m), ("v", v)] {
                st.insert(&format!("{name}.{suffix}"), &[x.len()], x);
            }
        }
        st.metadata.insert("format".into(), "persona-train-state".into());
        st.metadata.insert("step".into(), self.adam.steps().to_string());
        st.metadata.insert("total_steps".into(), total_steps.to_string());
        st.metadata.insert("seed".into(), self.cfg.seed.to_string());
        // The refined poses in f64, exactly: each value's bits in hex.
        let hex = |v: &[f64]| v.iter().map(|x| format!("{:016x}", x.to_bits())).collect::<Vec<_>>();
        let poses: serde_json::Map<String, serde_json::Value> = self
            .poses
            .iter()
            .map(|(k, p)| (k.clone(), serde_json::json!({ "values": hex(&p.pose.values), "m": hex(&p.m), "v": hex(&p.v), "steps": p.steps })))
            .collect();
        st.metadata.insert("poses".into(), serde_json::Value::Object(poses).to_string());
        let exprs: serde_json::Map<String, serde_json::Value> = self
            .exprs
            .iter()
            .map(|(k, e)| (k.clone(), serde_json::json!({ "values": hex(&e.values), "m": hex(&e.m), "v": hex(&e.v), "steps": e.steps })))
            .collect();
        st.metadata.insert("expressions".into(), serde_json::Value::Object(exprs).to_string());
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
        let mut state = Vec::new();
        for g in self.adam.groups() {
            let name = &g.config.name;
            let get = |s: &str| st.get(&file, &format!("{name}.{s}"), &[g.n as usize]).map(|x| x.to_vec());
            state.push((name.clone(), get("param")?, get("m")?, get("v")?));
        }
        self.adam.restore(step, &state)?;
        self.poses.clear();
        if let Some(text) = st.metadata.get("poses") {
            let bad = |k: &str| Error::input(&file, format!("__metadata__.poses.{k}"), format!("expected {POSE_VALUES} hex f64 values and a step count"));
            let v: serde_json::Value = serde_json::from_str(text).map_err(|_| bad(""))?;
            for (k, p) in v.as_object().ok_or_else(|| bad(""))? {
                let vals = |f: &str| -> Result<Vec<f64>> {
                    let a = p.get(f).and_then(|a| a.as_array()).filter(|a| a.len() == POSE_VALUES).ok_or_else(|| bad(k))?;
                    a.iter().map(|x| x.as_str().and_then(|s| u64::from_str_radix(s, 16).ok()).map(f64::from_bits).ok_or_else(|| bad(k))).collect()
                };
                let mut o = PoseOptimizer::new(PoseParams { values: vals("values")? }, self.cfg.lr_pose, self.cfg.lr_hands);
                o.m = vals("m")?;
                o.v = vals("v")?;
                o.steps = p.get("steps").and_then(|s| s.as_u64()).and_then(|s| u32::try_from(s).ok()).ok_or_else(|| bad(k))?;
                self.poses.insert(k.clone(), o);
            }
        }
        self.exprs.clear();
        if let Some(text) = st.metadata.get("expressions") {
            let count = self.avatar.expression.count;
            let bad = |k: &str| Error::input(&file, format!("__metadata__.expressions.{k}"), format!("expected {count} hex f64 values and a step count"));
            let v: serde_json::Value = serde_json::from_str(text).map_err(|_| bad(""))?;
            for (k, p) in v.as_object().ok_or_else(|| bad(""))? {
                let vals = |f: &str| -> Result<Vec<f64>> {
                    let a = p.get(f).and_then(|a| a.as_array()).filter(|a| a.len() == count).ok_or_else(|| bad(k))?;
                    a.iter().map(|x| x.as_str().and_then(|s| u64::from_str_radix(s, 16).ok()).map(f64::from_bits).ok_or_else(|| bad(k))).collect()
                };
                let steps = p.get("steps").and_then(|s| s.as_u64()).and_then(|s| u32::try_from(s).ok()).ok_or_else(|| bad(k))?;
                self.exprs.insert(k.clone(), ExprOptimizer { values: vals("values")?, m: vals("m")?, v: vals("v")?, steps });
            }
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
        if self.cfg.geometry {
            let seg: Vec<f32> = self.adam.group("seg_logits").param.read_vec(&self.dev, 3 * n)?;
            l.seg_colors = seg.iter().map(|&x| crate::math::sigmoid(x)).collect();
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
            l.net.triplane = t.param.read_vec(&self.dev, t.n as usize)?;
        }
        Ok(l)
    }
}
