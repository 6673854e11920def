//! LPIPS v0.1's two backbones as a list of layers: what the GPU pass and the CPU twin both walk.
//! Every convolution is followed by ReLU; the head reads the tapped ReLU outputs.

/// Which backbone.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LpipsNet {
    /// VGG16 (the trainer's perceptual loss).
    Vgg,
    /// AlexNet (the paper's reported metric).
    Alex,
}

impl LpipsNet {
    /// The prefix of its tensors in the weights file.
    pub fn name(self) -> &'static str {
        match self {
            LpipsNet::Vgg => "vgg",
            LpipsNet::Alex => "alex",
        }
    }

    pub fn parse(s: &str) -> Option<LpipsNet> {
        match s.to_ascii_lowercase().as_str() {
            "vgg" | "vgg16" => Some(LpipsNet::Vgg),
            "alex" | "alexnet" => Some(LpipsNet::Alex),
            _ => None,
        }
    }

    pub fn layers(self) -> Vec<Layer> {
        use Layer::*;
        let c = |cin, cout, ksize, stride, pad| Conv(ConvShape { cin, cout, ksize, stride, pad });
        let v = |cin, cout| c(cin, cout, 3, 1, 1);
        let pool = |ksize, stride| Pool { ksize, stride };
        match self {
            LpipsNet::Vgg => vec![
                v(3, 64), v(64, 64), Tap, pool(2, 2),
                v(64, 128), v(128, 128), Tap, pool(2, 2),
                v(128, 256), v(256, 256), v(256, 256), Tap, pool(2, 2),
                v(256, 512), v(512, 512), v(512, 512), Tap, pool(2, 2),
                v(512, 512), v(512, 512), v(512, 512), Tap,
            ],
            LpipsNet::Alex => vec![
                c(3, 64, 11, 4, 2), Tap, pool(3, 2),
                c(64, 192, 5, 1, 2), Tap, pool(3, 2),
                c(192, 384, 3, 1, 1), Tap,
                c(384, 256, 3, 1, 1), Tap,
                c(256, 256, 3, 1, 1), Tap,
            ],
        }
    }

    /// The convolutions in order.
    pub fn convs(self) -> Vec<ConvShape> {
        self.layers().into_iter().filter_map(|l| if let Layer::Conv(c) = l { Some(c) } else { None }).collect()
    }

    /// Channels of each tapped layer (the linear heads' widths).
    pub fn taps(self) -> Vec<u32> {
        let mut last = 3;
        let mut out = Vec::new();
        for l in self.layers() {
            match l {
                Layer::Conv(c) => last = c.cout,
                Layer::Tap => out.push(last),
                Layer::Pool { .. } => {}
            }
        }
        out
    }

    /// The smallest image edge every layer still has an output for.
    pub fn min_size(self) -> u32 {
        (1..4096).find(|&s| self.sizes(s, s).is_some()).unwrap_or(u32::MAX)
    }

    /// (height, width) after each layer for an input of h x w, or None if a layer has no output.
    pub fn sizes(self, h: u32, w: u32) -> Option<Vec<(u32, u32)>> {
        let (mut h, mut w) = (h, w);
        let mut out = Vec::new();
        for l in self.layers() {
            match l {
                Layer::Conv(c) => {
                    h = out_size(h, c.ksize, c.stride, c.pad)?;
                    w = out_size(w, c.ksize, c.stride, c.pad)?;
                }
                Layer::Pool { ksize, stride } => {
                    h = out_size(h, ksize, stride, 0)?;
                    w = out_size(w, ksize, stride, 0)?;
                }
                Layer::Tap => {}
            }
            out.push((h, w));
        }
        Some(out)
    }
}

/// One convolution (followed by ReLU).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvShape {
    pub cin: u32,
    pub cout: u32,
    pub ksize: u32,
    pub stride: u32,
    pub pad: u32,
}

impl ConvShape {
    /// Multiply-adds for one image of `out_h x out_w` outputs.
    pub fn macs(&self, out_h: u32, out_w: u32) -> u64 {
        self.cout as u64 * out_h as u64 * out_w as u64 * (self.cin * self.ksize * self.ksize) as u64
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layer {
    Conv(ConvShape),
    /// Max-pool, no padding, floor-sized output.
    Pool { ksize: u32, stride: u32 },
    /// The previous ReLU output feeds a linear head.
    Tap,
}

/// Output length of a window of `k` at stride `s` over `n` padded by `pad` on both sides.
pub fn out_size(n: u32, k: u32, s: u32, pad: u32) -> Option<u32> {
    let padded = n + 2 * pad;
    if padded < k {
        return None;
    }
    Some((padded - k) / s + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_follow_the_backbones() {
        assert_eq!(LpipsNet::Vgg.taps(), vec![64, 128, 256, 512, 512]);
        assert_eq!(LpipsNet::Alex.taps(), vec![64, 192, 384, 256, 256]);
        assert_eq!(LpipsNet::Vgg.convs().len(), 13);
        // AlexNet on 64x64: 15 after conv1, 7 after the pool, 3 after the second pool.
        let s = LpipsNet::Alex.sizes(64, 64).unwrap();
        assert_eq!(s[0], (15, 15));
        assert_eq!(s[2], (7, 7));
        assert_eq!(s[5], (3, 3));
        assert_eq!(LpipsNet::Vgg.sizes(32, 48).unwrap().last(), Some(&(2, 3)));
        assert_eq!(LpipsNet::Vgg.min_size(), 16);
        assert!(LpipsNet::Alex.sizes(16, 16).is_none());
        assert_eq!(LpipsNet::parse("AlexNet"), Some(LpipsNet::Alex));
    }
}
