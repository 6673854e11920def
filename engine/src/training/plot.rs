//! A small line chart (PSNR per step) drawn into an RGB image, with grid lines and numeric
//! labels from a built-in 3x5 digit font: no font files, no plotting crate.

const DIGITS: [[u8; 5]; 10] = [
    [0b111, 0b101, 0b101, 0b101, 0b111],
    [0b010, 0b110, 0b010, 0b010, 0b111],
    [0b111, 0b001, 0b111, 0b100, 0b111],
    [0b111, 0b001, 0b111, 0b001, 0b111],
    [0b101, 0b101, 0b111, 0b001, 0b001],
    [0b111, 0b100, 0b111, 0b001, 0b111],
    [0b111, 0b100, 0b111, 0b101, 0b111],
    [0b111, 0b001, 0b010, 0b010, 0b010],
    [0b111, 0b101, 0b111, 0b101, 0b111],
    [0b111, 0b101, 0b111, 0b001, 0b111],
];

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<f32>,
}

impl Canvas {
    fn set(&mut self, x: i64, y: i64, c: [f32; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            let i = (y as usize * self.w + x as usize) * 3;
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }
    fn line(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, c: [f32; 3]) {
        let n = ((x1 - x0).abs().max((y1 - y0).abs()) as usize).max(1);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            self.set((x0 + (x1 - x0) * t).round() as i64, (y0 + (y1 - y0) * t).round() as i64, c);
        }
    }
    /// Draws an unsigned number with its top-left corner at (x, y), 2x scale.
    fn number(&mut self, mut x: i64, y: i64, v: u64, c: [f32; 3]) {
        for ch in v.to_string().bytes() {
            let g = DIGITS[(ch - b'0') as usize];
            for (r, bits) in g.iter().enumerate() {
                for col in 0..3 {
                    if bits >> (2 - col) & 1 == 1 {
                        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                            self.set(x + col * 2 + dx, y + r as i64 * 2 + dy, c);
                        }
                    }
                }
            }
            x += 8;
        }
    }
}

/// PSNR (dB) against step as an RGB [H,W,3] image in [0, 1], `width` x `height`.
pub fn psnr_plot(psnr: &[f64], width: u32, height: u32) -> Vec<f32> {
    let (w, h) = (width as usize, height as usize);
    let mut cv = Canvas { w, h, px: vec![1.0; w * h * 3] };
    let finite: Vec<f64> = psnr.iter().copied().filter(|v| v.is_finite()).collect();
    let lo = (finite.iter().copied().fold(f64::INFINITY, f64::min) / 5.0).floor() * 5.0;
    let hi = (finite.iter().copied().fold(f64::NEG_INFINITY, f64::max) / 5.0).ceil() * 5.0;
    let (lo, hi) = if finite.is_empty() { (0.0, 5.0) } else if hi <= lo { (lo, lo + 5.0) } else { (lo, hi) };
    let (left, right, top, bottom) = (48.0, w as f64 - 16.0, 16.0, h as f64 - 32.0);
    let steps = psnr.len().max(2) as f64;
    let to_x = |s: f64| left + (right - left) * s / (steps - 1.0);
    let to_y = |v: f64| bottom - (bottom - top) * (v - lo) / (hi - lo);
    let grid = [0.85, 0.85, 0.85];
    let ink = [0.2, 0.2, 0.2];
    let mut db = lo;
    while db <= hi + 1e-9 {
        cv.line(left, to_y(db), right, to_y(db), grid);
        cv.number(4, to_y(db).round() as i64 - 5, db.max(0.0) as u64, ink);
        db += 5.0;
    }
    let tick = [1u64, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000].into_iter().find(|t| steps / *t as f64 <= 8.0).unwrap_or(10000);
    let mut s = 0u64;
    while (s as f64) < steps {
        let x = to_x(s as f64);
        cv.line(x, top, x, bottom, grid);
        cv.number(x.round() as i64 - 4, bottom as i64 + 8, s + 1, ink);
        s += tick;
    }
    cv.line(left, bottom, right, bottom, ink);
    cv.line(left, top, left, bottom, ink);
    let blue = [0.12, 0.35, 0.8];
    for i in 1..psnr.len() {
        let (a, b) = (psnr[i - 1], psnr[i]);
        if a.is_finite() && b.is_finite() {
            cv.line(to_x((i - 1) as f64), to_y(a), to_x(i as f64), to_y(b), blue);
        }
    }
    cv.px
}
