//! The trainer's per-size buffers and loss terms, and each frame's targets written into them
//! (its pixels, maps, background and albedo, and which terms weigh what on it).
use super::*;

impl AvatarTrainer {
    /// Whether the step renders the seam map and learns `rgb_aux` (seams need the geometry's
    /// sixteen-channel render).
    pub(super) fn seams_on(&self) -> bool {
        self.cfg.seams && self.cfg.geometry
    }

    /// Makes the buffers and loss terms for frames of `w` x `h`, once.
    pub(super) fn per_size(&mut self, w: u32, h: u32) -> Result<()> {
        if !self.sizes.contains_key(&(w, h)) {
            let dev = &self.dev;
            let px = (w * h) as u64;
            let rgb = Buffer::new(dev, "train.target_rgb", px * 12)?;
            let mask = Buffer::new(dev, "train.target_mask", px * 4)?;
            let normal = Buffer::new(dev, "train.target_normal", px * 12)?;
            let seg = Buffer::new(dev, "train.target_seg", px * 12)?;
            let seg_fg = Buffer::new(dev, "train.target_seg_fg", px * 4)?;
            let depth = Buffer::new(dev, "train.target_depth", px * 4)?;
            let seams = if self.seams_on() { Some(Seams::new(dev, w, h, self.cfg.seam_weight)?) } else { None };
            let pixel_weight = seams.as_ref().map(|s| s.weight());
            let terms = |iw: f32| {
                let mut t = image_and_mask_terms(&rgb, &mask, iw, self.cfg.mask_weight, pixel_weight);
                t.push(LossTerm { kind: LossKind::L2 { weight: None, mask: None }, channels: Channels::Features { first: 0, count: 3 }, target: rgb.clone(), weight: 0.0 });
                t
            };
            // The base and the refined render's terms: the same, the refined's image weight
            // scaled (the release's `img_refined`, `geo_refined`, `img_aux_refined`).
            let all_terms = |iw: f32| {
                let mut t = terms(iw);
                if self.cfg.geometry {
                    // Weights are set per frame (its split and which maps it has).
                    t.push(LossTerm { kind: LossKind::DepthSilog, channels: Channels::Features { first: 9, count: 1 }, target: depth.clone(), weight: 0.0 });
                    t.push(LossTerm { kind: LossKind::Normal, channels: Channels::Features { first: 3, count: 3 }, target: normal.clone(), weight: 0.0 });
                    t.push(LossTerm { kind: LossKind::L1 { weight: None, mask: Some(seg_fg.clone()) }, channels: Channels::Features { first: 6, count: 3 }, target: seg.clone(), weight: 0.0 });
                }
                if seams.is_some() {
                    // The auxiliary colour against the frame (weights set per frame: generated only).
                    t.extend(image_terms(Channels::Features { first: AUX, count: 3 }, &rgb, 0.0, None));
                }
                t
            };
            let loss = Loss::new(dev, w, h, all_terms(self.cfg.image_weight))?;
            let loss_ref = Loss::new(dev, w, h, all_terms(self.cfg.image_weight * self.cfg.refined_image_weight))?;
            let seams_ref = if seams.is_some() && self.cfg.deform { Some(Seams::new(dev, w, h, self.cfg.seam_weight)?) } else { None };
            let lpips = match &self.lpips {
                Some(wt) if self.cfg.lpips_weight != 0.0 && wt.net.sizes(h, w).is_some() => Some(Lpips::new(dev, wt, w, h)?),
                _ => None,
            };
            let c = self.channels;
            // The auxiliary channels and the seam map are rendered with the geometry detached,
            // and no loss reaches the seam map.
            let cot = |c: u32| -> Result<Cotangents> {
                let mut t = Cotangents::new(dev, w, h, c)?;
                t.geometry_channels = c.min(GEOMETRY_CHANNELS);
                t.cotangent_channels = c.min(CANONICAL);
                Ok(t)
            };
            let background = Buffer::new(dev, "train.background", px * c as u64 * 4)?;
            let albedo = if self.cfg.albedo_weight != 0.0 { Some(AlbedoTerm::new(dev, w, h, self.cfg.albedo_weight, seams.as_ref().map(|s| s.weight()))?) } else { None };
            self.sizes.insert((w, h), PerSize { loss, loss_ref, cot_ref: cot(c)?, lpips, rgb, mask, cot: cot(c)?, normal, seg, seg_fg, depth, seams, seams_ref, background, albedo, albedo_on: false });
        }
        Ok(())
    }

    /// Writes the frame's targets and sets its geometry terms' weights: 1 on generated
    /// frames, `geometry_photo_weight` on the photo, 0 for a map the frame lacks.
    pub(super) fn write_targets(&mut self, split: &str, frame: &FrameInfo, data: &FrameData) -> Result<()> {
        let (w, h) = (frame.width, frame.height);
        self.per_size(w, h)?;
        let px = (w * h) as usize;
        if data.rgb.len() != 3 * px || data.mask.len() != px {
            return Err(Error::Invalid(format!("frame {}: {} colour and {} mask values for {w}x{h}", frame.id, data.rgb.len(), data.mask.len())));
        }
        let (dev, cfg) = (&self.dev, &self.cfg);
        self.patch_cam = None;
        self.geo_cam = None;
        if let (Some(face), false, true) = (&mut self.face, split.starts_with("generated"), self.cfg.face_geo_weight != 0.0) {
            self.geo_cam = Some(face.write_geo(&render_camera(&frame.camera), &data.rgb, data.face.as_ref().map(|p| p.bbox))?);
        }
        if let (Some(face), Some(p), false, true) = (&mut self.face, &data.face, split.starts_with("generated"), self.cfg.face_patch_weight != 0.0) {
            if p.rgb.len() != 3 * (p.width * p.height) as usize {
                return Err(Error::Invalid(format!("frame {}: {} face patch values for {}x{}", frame.id, p.rgb.len(), p.width, p.height)));
            }
            face.write_patch(p.width, p.height, &p.rgb)?;
            self.patch_cam = Some(p.camera(&render_camera(&frame.camera)));
        }
        let ps = self.sizes.get_mut(&(w, h)).expect("made above");
        ps.rgb.write(dev, 0, bytemuck::cast_slice(&data.rgb))?;
        ps.mask.write(dev, 0, bytemuck::cast_slice(&data.mask))?;
        let c = self.channels as usize;
        // Which colour a channel's background is: the colour's own, or the auxiliary colour's.
        let colour = |k: usize| match k {
            0..3 => Some(k),
            _ if cfg.geometry && (AUX as usize..AUX as usize + 3).contains(&k) => Some(k - AUX as usize),
            _ => None,
        };
        let bg: Vec<f32> = (0..px * c).map(|e| colour(e % c).map_or(self.settings.background[e % c], |k| data.rgb[3 * (e / c) + k])).collect();
        ps.background.write(dev, 0, bytemuck::cast_slice(&bg))?;
        ps.albedo_on = false;
        if let (Some(term), Some(albedo), false) = (&ps.albedo, &data.albedo, split.starts_with("generated")) {
            if albedo.len() != 3 * px {
                return Err(Error::Invalid(format!("frame {}: {} albedo values for {w}x{h}", frame.id, albedo.len())));
            }
            term.target.write(dev, 0, bytemuck::cast_slice(albedo))?;
            ps.albedo_on = true;
        }
        if !cfg.geometry {
            return Ok(());
        }
        let geo = if split.starts_with("generated") { 1.0 } else { cfg.geometry_photo_weight };
        if let Some((depth, valid)) = &data.depth {
            let t: Vec<f32> = depth.iter().zip(valid).map(|(d, v)| if *v > 0.5 && d.is_finite() { *d } else { 0.0 }).collect();
            ps.depth.write(dev, 0, bytemuck::cast_slice(&t))?;
        }
        if let Some((normal, valid)) = &data.normal {
            let t: Vec<f32> = (0..3 * px).map(|k| if valid[k / 3] > 0.5 { (normal[k] + 1.0) / 2.0 } else { 0.0 }).collect();
            ps.normal.write(dev, 0, bytemuck::cast_slice(&t))?;
        }
        if let Some((seg, valid)) = &data.seg {
            let t: Vec<f32> = (0..3 * px).map(|k| if valid[k / 3] > 0.5 { seg[k] } else { 0.0 }).collect();
            let fg: Vec<f32> = (0..px).map(|p| t[3 * p..3 * p + 3].iter().any(|&x| x != 0.0) as u8 as f32).collect();
            ps.seg.write(dev, 0, bytemuck::cast_slice(&t))?;
            ps.seg_fg.write(dev, 0, bytemuck::cast_slice(&fg))?;
        }
        let on = |b: bool| if b { geo } else { 0.0 };
        for loss in [&mut ps.loss, &mut ps.loss_ref] {
            loss.set_weight(DEPTH_TERM, on(data.depth.is_some()) * cfg.depth_weight);
            loss.set_weight(NORMAL_TERM, on(data.normal.is_some()));
            loss.set_weight(SEG_TERM, on(data.seg.is_some()));
        }
        if ps.seams.is_some() {
            // The auxiliary colour learns from the refined render where there is one (the
            // release's `img_aux_refined`), else from the base render.
            let aux = if split.starts_with("generated") { cfg.aux_weight } else { 0.0 };
            let (base, refined) = if cfg.deform { (0.0, aux) } else { (aux, 0.0) };
            for (loss, wt) in [(&mut ps.loss, base), (&mut ps.loss_ref, refined)] {
                loss.set_weight(AUX_TERM, 0.8 * wt);
                loss.set_weight(AUX_TERM + 1, 0.2 * wt);
            }
        }
        Ok(())
    }
}
