//! A whole training run without checkpoints (what `persona ablate` runs per variant): the
//! schedule of `cfg`, each frame read once and kept, one step per scheduled frame.
use super::avatar::{schedule, AvatarTrainer, TrainConfig, TrainStep};
use crate::avatar::file::Learnables;
use crate::avatar::Avatar;
use crate::data::subject::{FrameData, Subject};
use crate::passes::lpips::LpipsWeights;
use crate::{Device, Result};
use std::collections::HashMap;

/// Trains `avatar` from `learn` on `subject`; `progress(step, total, result)` after each step.
pub fn train_subject(dev: &Device, subject: &Subject, avatar: Avatar, learn: Learnables, cfg: &TrainConfig, lpips: Option<LpipsWeights>, progress: &mut dyn FnMut(u32, u32, &TrainStep)) -> Result<AvatarTrainer> {
    let order = schedule(subject, cfg);
    let total = order.len() as u32;
    let mut trainer = AvatarTrainer::new(dev, avatar, learn, cfg, total, lpips)?;
    let mut cache: HashMap<(usize, usize), FrameData> = HashMap::new();
    for (s, &(si, fi)) in order.iter().enumerate() {
        let split = &subject.splits[si];
        if !cache.contains_key(&(si, fi)) {
            cache.insert((si, fi), split.load(fi)?);
        }
        let (r, _) = trainer.step(&split.name, &split.frames[fi], &cache[&(si, fi)], false)?;
        progress(s as u32 + 1, total, &r);
    }
    Ok(trainer)
}
