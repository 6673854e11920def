//! What the trainer reports between steps: refined poses, the last step's terms and maps.
use super::*;

impl AvatarTrainer {
    /// The refined pose of frame `id` of `split`, with its refined expression where those are
    /// refined (None before its first step).
    pub fn pose(&self, split: &str, id: u64) -> Option<crate::animation::MotionFrame> {
        let key = format!("{split}/{id}");
        let mut f = self.poses.get(&key).map(|p| p.pose.to_frame(&crate::animation::MotionFrame::rest()))?;
        if let Some(e) = self.exprs.get(&key) {
            f.expression = e.values.clone();
        }
        Some(f)
    }

    /// The last step's seam boundary and image weight at `w` x `h` (None without seams).
    pub fn seam_maps(&self, w: u32, h: u32) -> Result<Option<(Vec<f32>, Vec<f32>)>> {
        match self.sizes.get(&(w, h)).and_then(|ps| ps.seams.as_ref()) {
            Some(s) => Ok(Some((s.boundary(&self.dev)?, s.weights(&self.dev)?))),
            None => Ok(None),
        }
    }

    /// The mean offsets' Laplacian weight at this avatar's subdivision level.
    pub fn lap_mean_weight(&self) -> f32 {
        self.cfg.lap_mean_weight * level_scale(self.avatar.subdivisions)
    }

    /// The last step's unweighted regulariser values: the Laplacians of the mean offsets, the
    /// scales (both meshes) and the colours, the hands' colour term, and the refined means'
    /// Laplacian (0 without the refined render), and the inner mouth's colour term (0 without
    /// an inner mouth).
    pub fn regularizers(&self) -> Result<[f64; 6]> {
        let v: Vec<f32> = self.regs.values.read_vec(&self.dev, 7)?;
        let refined = if self.refined.is_some() { v[5] as f64 } else { 0.0 };
        let mouth = if self.regs.mouth_rgb.is_some() { v[6] as f64 } else { 0.0 };
        Ok([v[0] as f64, (v[1] + v[2]) as f64, v[3] as f64, v[4] as f64, refined, mouth])
    }

    /// The inner mouth's and its ring's Gaussians (empty without an inner mouth).
    pub fn mouth(&self) -> (Vec<u32>, Vec<u32>) {
        if self.regs.mouth_rgb.is_some() { super::super::parts::mouth_sets(&self.avatar) } else { (Vec::new(), Vec::new()) }
    }

    /// The last step's unweighted part terms at size `w` x `h`: the hands' mask L1 and their
    /// colours' TV (each the mean of the two hands', as the release's over [2,H,W]), and the
    /// eyes' mask L1 (0 where a part is absent or off).
    pub fn part_losses(&self, w: u32, h: u32) -> Result<[f32; 3]> {
        let mut out = [0.0f32; 3];
        if let Some(parts) = &self.parts {
            for (kind, p) in &parts.list {
                let (m, tv) = p.values(w, h)?;
                match kind {
                    PartKind::Hand => {
                        out[0] += m / 2.0;
                        out[1] += tv / 2.0;
                    }
                    PartKind::Eyes => out[2] = m,
                }
            }
        }
        Ok(out)
    }

    /// The parts' renders (name, Gaussians), for figures and tests.
    pub fn parts(&self) -> Vec<(String, usize)> {
        self.parts.as_ref().map_or(Vec::new(), |p| p.list.iter().map(|(_, r)| (r.name.clone(), r.len())).collect())
    }

    /// The last step's mesh coverage of part `name` at `w` x `h`.
    pub fn part_target(&self, name: &str, w: u32, h: u32) -> Result<Option<Vec<f32>>> {
        match self.parts.as_ref().and_then(|p| p.list.iter().find(|(_, r)| r.name == name)) {
            Some((_, r)) => r.target(&self.dev, w, h),
            None => Ok(None),
        }
    }

    /// The last step's unweighted geometry terms (depth, normal, segmentation), with geometry.
    pub fn geometry_losses(&self, w: u32, h: u32) -> Result<Option<[f32; 3]>> {
        match self.sizes.get(&(w, h)) {
            Some(ps) if self.cfg.geometry => {
                let v = ps.loss.values()?;
                Ok(Some([v[DEPTH_TERM], v[NORMAL_TERM], v[SEG_TERM]]))
            }
            _ => Ok(None),
        }
    }

    /// The face's terms after the last photo step: `face_geo` (weighted), and the patch terms' unweighted values (face colour L1, its SSIM, initial
    /// colour L1, seam L1, seam SSIM, coverage L1) with the patch's composite x [P,9], the
    /// face's coverage m [P] and the face mesh's [P] at `patch` = (width, height). None with
    /// the face terms off.
    #[allow(clippy::type_complexity)]
    pub fn face_terms(&self, (pw, ph): (u32, u32)) -> Result<Option<(f64, Vec<f32>, Option<[Vec<f32>; 3]>)>> {
        match &self.face {
            Some(f) => Ok(Some((f.geo_total()?, f.patch_values(pw, ph)?, f.patch_images(pw, ph)?))),
            None => Ok(None),
        }
    }

    /// The refined render's last terms at `w` x `h` (the base's order: image L1, SSIM, mask,
    /// MSE, then with geometry depth, normal, segmentation, then the auxiliary colour's L1 and
    /// SSIM) and its seam boundary (on the photo, with seams). None without the refined render.
    #[allow(clippy::type_complexity)]
    pub fn refined_terms(&self, w: u32, h: u32) -> Result<Option<(Vec<f32>, Option<Vec<f32>>)>> {
        match (self.sizes.get(&(w, h)), &self.refined) {
            (Some(ps), Some(_)) => Ok(Some((ps.loss_ref.values()?, ps.seams_ref.as_ref().map(|s| s.boundary(&self.dev)).transpose()?))),
            _ => Ok(None),
        }
    }
}
