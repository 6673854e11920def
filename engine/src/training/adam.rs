//! Adam on the GPU: parameter groups with their own learning rate, betas and eps (PERSONA uses
//! eps 1e-15), a step schedule (learning rates scaled by a factor from a fraction of the steps
//! on), and a count of non-finite gradients per group, reported by name after the step.
use crate::device::{Buffer, Device, Recorder, Texels};
use crate::{Error, Result};
use persona_kernels::{AdamStepPush, AdamStepSpec};

/// Hyper-parameters of one group.
#[derive(Clone, Debug)]
pub struct GroupConfig {
    pub name: String,
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
}

impl GroupConfig {
    pub fn new(name: &str, lr: f64) -> Self {
        GroupConfig { name: name.into(), lr, beta1: 0.9, beta2: 0.999, eps: 1e-15 }
    }
}

/// Learning rates times `factor` once `step >= at_fraction * total_steps` (PERSONA: / 10 at 75%).
#[derive(Clone, Copy, Debug)]
pub struct Schedule {
    pub total_steps: u32,
    pub at_fraction: f64,
    pub factor: f64,
}

impl Schedule {
    pub fn scale(&self, step: u32) -> f64 {
        if step as f64 >= self.at_fraction * self.total_steps as f64 { self.factor } else { 1.0 }
    }
}

/// One optimised tensor: its values, its gradient (written by the caller each step), moments.
pub struct Group {
    pub config: GroupConfig,
    pub n: u32,
    pub param: Buffer,
    pub grad: Buffer,
    m: Buffer,
    v: Buffer,
}

pub struct Adam {
    dev: Device,
    groups: Vec<Group>,
    /// [groups] u32 non-finite gradients seen in the last step.
    bad: Buffer,
    step: u32,
    pub schedule: Option<Schedule>,
}

impl Adam {
    /// Groups from (config, initial values).
    pub fn new(dev: &Device, groups: Vec<(GroupConfig, Vec<f32>)>) -> Result<Adam> {
        let mut out = Vec::new();
        for (config, init) in groups {
            let bytes = init.len() as u64 * 4;
            let zeros = vec![0.0f32; init.len()];
            out.push(Group {
                n: init.len() as u32,
                param: Buffer::from_slice(dev, &format!("{}.param", config.name), &init)?,
                grad: Buffer::new(dev, &format!("{}.grad", config.name), bytes)?,
                m: Buffer::from_slice(dev, &format!("{}.adam_m", config.name), &zeros)?,
                v: Buffer::from_slice(dev, &format!("{}.adam_v", config.name), &zeros)?,
                config,
            });
        }
        Ok(Adam { dev: dev.clone(), bad: Buffer::new(dev, "adam.nonfinite", out.len().max(1) as u64 * 4)?, groups: out, step: 0, schedule: None })
    }

    pub fn group(&self, name: &str) -> &Group {
        self.groups.iter().find(|g| g.config.name == name).unwrap_or_else(|| panic!("no parameter group {name}"))
    }

    pub fn groups(&self) -> &[Group] {
        &self.groups
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u32 {
        self.step
    }

    /// Records one step of every group (gradients must be in place before it runs). With a
    /// `guard` (a sort's state), the step moves nothing when that sort overflowed, so the
    /// caller can record it again; `finish_step` counts it once it has run. A step over several
    /// renders passes one guard they all fold into (`guard_or`).
    pub fn record_step(&mut self, rec: &mut Recorder, guard: Option<&Buffer>) -> Result<()> {
        let t = self.step + 1;
        let scale = self.schedule.map_or(1.0, |s| s.scale(t - 1));
        rec.stage("adam_step");
        rec.fill(&self.bad, 0);
        for (i, g) in self.groups.iter().enumerate() {
            let c = &g.config;
            let push = AdamStepPush {
                param: g.param.gpu(),
                grad: g.grad.gpu(),
                m: g.m.gpu(),
                v: g.v.gpu(),
                bad: self.bad.gpu_at(4 * i as u64),
                guard: guard.map_or(Default::default(), |b| b.gpu()),
                n: g.n,
                lr: (c.lr * scale) as f32,
                beta1: c.beta1 as f32,
                beta2: c.beta2 as f32,
                eps: c.eps as f32,
                bias1: (1.0 - c.beta1.powi(t as i32)) as f32,
                bias2: (1.0 - c.beta2.powi(t as i32)) as f32,
                _pad: 0,
            };
            let buffers = [&g.param, &g.grad, &g.m, &g.v];
            if g.n.is_multiple_of(4) && rec.vec4_texels(&buffers, true) {
                // Four parameters an invocation, each input one vec4 texel (QUADS, on Mesa 25
                // as well); a workgroup then takes 512 pairs of them.
                let texels = buffers.map(Texels::vec4s);
                rec.dispatch_texels(&persona_kernels::ADAM_STEP_TEXELS, &push, &AdamStepSpec { quads: 1 }, &texels, g.n.div_ceil(2) as u64)?;
            } else {
                rec.dispatch_lane_texels(&persona_kernels::ADAM_STEP_TEXELS, &push, &buffers.map(Texels::floats), g.n as u64)?;
            }
        }
        Ok(())
    }

    /// Every group's (name, values, first moment, second moment), for a checkpoint.
    pub fn state(&self) -> Result<Vec<(String, Vec<f32>, Vec<f32>, Vec<f32>)>> {
        self.groups
            .iter()
            .map(|g| {
                let n = g.n as usize;
                Ok((g.config.name.clone(), g.param.read_vec(&self.dev, n)?, g.m.read_vec(&self.dev, n)?, g.v.read_vec(&self.dev, n)?))
            })
            .collect()
    }

    /// Continues from a checkpoint: `step` steps taken, each group's values and moments.
    pub fn restore(&mut self, step: u32, state: &[(String, Vec<f32>, Vec<f32>, Vec<f32>)]) -> Result<()> {
        for g in &self.groups {
            let (_, p, m, v) = state.iter().find(|s| s.0 == g.config.name).ok_or_else(|| Error::Invalid(format!("checkpoint has no group {}", g.config.name)))?;
            if [p.len(), m.len(), v.len()] != [g.n as usize; 3] {
                return Err(Error::Invalid(format!("checkpoint group {} holds {} values, {} expected", g.config.name, p.len(), g.n)));
            }
            g.param.write(&self.dev, 0, bytemuck::cast_slice(p))?;
            g.m.write(&self.dev, 0, bytemuck::cast_slice(m))?;
            g.v.write(&self.dev, 0, bytemuck::cast_slice(v))?;
        }
        self.step = step;
        Ok(())
    }

    /// Counts the step recorded last, once it ran (and was not voided by its guard).
    pub fn finish_step(&mut self) {
        self.step += 1;
    }

    /// After a step ran: an error naming the first group whose gradient had NaN or infinities
    /// (those entries were skipped, so the parameters stay finite).
    pub fn check(&self) -> Result<()> {
        let bad: Vec<u32> = self.bad.read_vec(&self.dev, self.groups.len())?;
        for (g, &b) in self.groups.iter().zip(&bad) {
            if b > 0 {
                return Err(Error::NonFinite { tensor: format!("gradient of {}", g.config.name), count: b as u64, step: self.step });
            }
        }
        Ok(())
    }
}
