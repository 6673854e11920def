//! Small line charts (PSNR and loss per step) drawn into an RGB image, with grid lines, numeric
//! labels and titles from a built-in 3x5 font: no font files, no plotting crate.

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

/// The letters the charts' titles use.
const LETTERS: [(u8, [u8; 5]); 8] = [
    (b'P', [0b111, 0b101, 0b111, 0b100, 0b100]),
    (b'S', [0b111, 0b100, 0b111, 0b001, 0b111]),
    (b'N', [0b101, 0b111, 0b111, 0b111, 0b101]),
    (b'R', [0b110, 0b101, 0b110, 0b101, 0b101]),
    (b'D', [0b110, 0b101, 0b101, 0b101, 0b110]),
    (b'B', [0b110, 0b101, 0b110, 0b101, 0b110]),
    (b'L', [0b100, 0b100, 0b100, 0b100, 0b111]),
    (b'O', [0b111, 0b101, 0b101, 0b101, 0b111]),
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
    /// Draws `text` (digits, '.', space and the letters of `LETTERS`) with its top-left corner
    /// at (x, y), 2x scale.
    fn text(&mut self, mut x: i64, y: i64, text: &str, c: [f32; 3]) {
        for ch in text.bytes() {
            let g = match ch {
                b'0'..=b'9' => DIGITS[(ch - b'0') as usize],
                b'.' => [0, 0, 0, 0, 0b010],
                _ => LETTERS.iter().find(|l| l.0 == ch).map_or([0; 5], |l| l.1),
            };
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
    cv.panel(psnr, 16.0, h as f64 - 32.0, Axis::Decibels, BLUE, "PSNR DB");
    cv.px
}

/// A training run's curves as one RGB [H,W,3] image in [0, 1]: PSNR (dB) against step above,
/// the loss on a log scale below.
pub fn training_plot(loss: &[f64], psnr: &[f64], width: u32, height: u32) -> Vec<f32> {
    let (w, h) = (width as usize, height as usize);
    let mut cv = Canvas { w, h, px: vec![1.0; w * h * 3] };
    let mid = (h / 2) as f64;
    cv.panel(psnr, 16.0, mid - 32.0, Axis::Decibels, BLUE, "PSNR DB");
    cv.panel(loss, mid + 16.0, h as f64 - 32.0, Axis::Log10, RED, "LOSS");
    cv.px
}

const BLUE: [f32; 3] = [0.12, 0.35, 0.8];
const RED: [f32; 3] = [0.8, 0.2, 0.15];
const GRID: [f32; 3] = [0.85, 0.85, 0.85];
const INK: [f32; 3] = [0.2, 0.2, 0.2];

/// How a panel's vertical axis runs.
#[derive(Clone, Copy, PartialEq)]
enum Axis {
    /// Linear, grid lines every 5 (dB).
    Decibels,
    /// log10 of positive values, grid lines at powers of ten.
    Log10,
}

impl Canvas {
    /// One curve against step between rows `top` and `bottom`, with its grid, labels and title.
    fn panel(&mut self, values: &[f64], top: f64, bottom: f64, axis: Axis, colour: [f32; 3], title: &str) {
        let map = |v: f64| match axis {
            Axis::Decibels => v,
            Axis::Log10 => v.log10(),
        };
        let finite: Vec<f64> = values.iter().map(|&v| map(v)).filter(|v| v.is_finite()).collect();
        let unit = if axis == Axis::Decibels { 5.0 } else { 1.0 };
        let lo = (finite.iter().copied().fold(f64::INFINITY, f64::min) / unit).floor() * unit;
        let hi = (finite.iter().copied().fold(f64::NEG_INFINITY, f64::max) / unit).ceil() * unit;
        let (lo, hi) = if finite.is_empty() { (0.0, unit) } else if hi <= lo { (lo, lo + unit) } else { (lo, hi) };
        let (left, right) = (56.0, self.w as f64 - 16.0);
        let steps = values.len().max(2) as f64;
        let to_x = |s: f64| left + (right - left) * s / (steps - 1.0);
        let to_y = |v: f64| bottom - (bottom - top) * (v - lo) / (hi - lo);
        let mut g = lo;
        while g <= hi + 1e-9 {
            self.line(left, to_y(g), right, to_y(g), GRID);
            let label = match axis {
                Axis::Decibels => format!("{}", g.max(0.0) as u64),
                // 10^g written out: 0.001, 0.01, 0.1, 1, 10, ...
                Axis::Log10 if g < 0.0 => format!("{:.*}", (-g) as usize, 10f64.powf(g)),
                Axis::Log10 => format!("{}", 10f64.powf(g).round() as u64),
            };
            self.text(4, to_y(g).round() as i64 - 5, &label, INK);
            g += unit;
        }
        let tick = [1u64, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000].into_iter().find(|t| steps / *t as f64 <= 8.0).unwrap_or(10000);
        let mut s = 0u64;
        while (s as f64) < steps {
            let x = to_x(s as f64);
            self.line(x, top, x, bottom, GRID);
            self.text(x.round() as i64 - 4, bottom as i64 + 8, &(s + 1).to_string(), INK);
            s += tick;
        }
        self.line(left, bottom, right, bottom, INK);
        self.line(left, top, left, bottom, INK);
        self.text(left as i64 + 8, top as i64 + 4, title, colour);
        for i in 1..values.len() {
            let (a, b) = (map(values[i - 1]), map(values[i]));
            if a.is_finite() && b.is_finite() {
                self.line(to_x((i - 1) as f64), to_y(a), to_x(i as f64), to_y(b), colour);
            }
        }
    }
}
