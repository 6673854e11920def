//! The portable radix sort and the multi-level scan it stands on.
//!
//! Stable LSD radix sort of u32 key/value pairs, 8 bits a pass: `sort_count` (per-block digit
//! histograms), `sort_scan` (one workgroup scans the digit-major histogram), `sort_scatter`
//! (a stable local sort of each block in shared memory gives every key its rank). No subgroup
//! operations, no inter-workgroup forward progress (no decoupled look-back): each pass is three
//! dependent dispatches. The key count may come from the GPU
//! (`sort_setup` turns it into indirect dispatches), so a frame never reads it back.
//!
//! On a CPU device (`DeviceInfo::cpu_layouts`) the passes run in the serial layout instead:
//! `sort_count_serial`, `sort_scan_serial`, `sort_scatter_serial`, one invocation walking one
//! segment of consecutive keys with its own counters, as a CPU radix sort does, in digits of up
//! to 11 bits where the sort is long enough for their counters (`serial_digits`). The block
//! sort's local ranking is shared-memory traffic, and on lavapipe every shared access at a
//! computed index is a loop over the lanes (~900 cycles a key and pass on Mesa 22.3); a
//! serial pass costs a gather or two, a counter update and one or two stores a key (the
//! middle passes move (key, value) pairs).
use crate::device::{Buffer, Device, Recorder, Texels};
use crate::Result;
use persona_kernels::consts::{SCAN_BLOCK, SORT_BINS, SORT_BLOCK, SORT_RADIX_BITS};
use persona_kernels::cpu::sort::{serial_digit_max, serial_digits, serial_segments_max, sort_passes};
use persona_kernels::{
    ScanAddPush, ScanBlocksPush, SortCountPush, SortCountSerialPush, SortCountSerialSpec, SortScanPush, SortScanSerialPush, SortScanSerialSpec, SortScatterPush, SortScatterSerialPush, SortScatterSpec, SortScatterSerialSpec, SortSetupPush,
};

/// In-place exclusive scan of `n` u32 values, any length.
pub struct Scan {
    n: u32,
    /// Block totals of each level; the last holds one value, the grand total.
    levels: Vec<(Buffer, u32)>,
}

impl Scan {
    pub fn new(dev: &Device, name: &str, n: u32) -> Result<Scan> {
        let mut levels = Vec::new();
        let mut len = n;
        loop {
            len = len.div_ceil(SCAN_BLOCK);
            levels.push((Buffer::new(dev, &format!("{name}.scan_sums{}", levels.len()), len as u64 * 4)?, len));
            if len <= 1 {
                break;
            }
        }
        Ok(Scan { n, levels })
    }

    pub fn len(&self) -> u32 {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The buffer whose first u32 is the sum of all values, once `record`'s work has run.
    pub fn total(&self) -> &Buffer {
        &self.levels.last().unwrap().0
    }

    /// Records the scan of `data[0..n]`.
    pub fn record(&self, rec: &mut Recorder, data: &Buffer) -> Result<()> {
        if self.n == 0 {
            rec.fill(self.total(), 0);
            return Ok(());
        }
        let mut chain = vec![(data, self.n)];
        chain.extend(self.levels.iter().map(|(b, n)| (b, *n)));
        for l in 0..self.levels.len() {
            let push = ScanBlocksPush { data: chain[l].0.gpu(), sums: chain[l + 1].0.gpu(), n: chain[l].1, _pad: 0 };
            rec.dispatch(&push, chain[l].1)?;
        }
        for l in (0..self.levels.len().saturating_sub(1)).rev() {
            let push = ScanAddPush { data: chain[l].0.gpu(), sums: chain[l + 1].0.gpu(), n: chain[l].1, _pad: 0 };
            rec.dispatch(&push, chain[l].1)?;
        }
        Ok(())
    }
}

/// What `RadixSort::record` sorted, and where the sorted pairs are (the buffers passed in or
/// the sort's scratch, by the parity of its passes).
#[derive(Clone)]
pub struct Sorted {
    pub keys: Buffer,
    pub vals: Buffer,
    /// [16] u32: sorted count (clamped to capacity) at 0, requested count at 1, the indirect
    /// dispatch of its 4096-key blocks at 2..5 (the serial layout's at 8..11).
    pub state: Buffer,
}

/// A serial pass's input or output: keys and values in two buffers, or (key, value) pairs in one.
#[derive(Clone, Copy)]
enum Io<'a> {
    Split(&'a Buffer, &'a Buffer),
    Pairs(&'a Buffer),
}

/// A stable radix sort with room for `capacity` pairs.
pub struct RadixSort {
    capacity: u32,
    /// The passes' other buffers: keys and values (4 bytes a pair each); on a CPU device 8
    /// bytes a pair each, the serial layout's middle passes' (key, value) pairs in turn (and a
    /// one-pass sort's keys and values).
    keys_scratch: Buffer,
    vals_scratch: Buffer,
    /// [256, blocks] u32 digit-major histogram, scanned in place each pass (in the serial
    /// layout [segments, 256], segment-major).
    hist: Buffer,
    /// [16] u32: count, requested count, indirect dispatch (x, y, z), blocks, overflowed, 0,
    /// the serial layout's dispatch (x, y, z), segments and segment length.
    state: Buffer,
}

impl RadixSort {
    pub fn new(dev: &Device, name: &str, capacity: u32) -> Result<RadixSort> {
        let blocks = capacity.div_ceil(SORT_BLOCK).max(1);
        let serial = if dev.info().cpu_layouts { serial_table_len(capacity) } else { 0 };
        let pair = if dev.info().cpu_layouts { 8 } else { 4 };
        Ok(RadixSort {
            capacity,
            keys_scratch: Buffer::new(dev, &format!("{name}.keys_scratch"), capacity as u64 * pair)?,
            vals_scratch: Buffer::new(dev, &format!("{name}.vals_scratch"), capacity as u64 * pair)?,
            hist: Buffer::new(dev, &format!("{name}.hist"), (SORT_BINS as u64 * blocks as u64).max(serial) * 4)?,
            state: Buffer::new(dev, &format!("{name}.state"), 64)?,
        })
    }

    pub fn capacity(&self) -> u32 {
        self.capacity
    }
    /// [8] u32: sorted count (clamped to capacity) at 0, requested count at 1.
    pub fn state(&self) -> &Buffer {
        &self.state
    }

    /// Records a stable sort of the first `count` pairs of `keys`/`vals`, where `count` is the
    /// u32 at the start of `count_src` (clamped to the capacity; the requested count stays in
    /// `state()[1]` for overflow checks). Keys must be below `2^bits`.
    pub fn record(&self, rec: &mut Recorder, keys: &Buffer, vals: &Buffer, count_src: &Buffer, bits: u32) -> Result<Sorted> {
        self.record_values(rec, keys, vals, false, count_src, bits)
    }

    /// `record` where each key's value is its index: the first pass makes them, so whoever
    /// writes the keys need not write `vals` (its contents are not read; the sorted values
    /// may land there, as `Sorted` says). A frame's depth and tile sorts: one store a key
    /// fewer in `project_fwd` and `emit_isects`, and one fetch fewer in the first pass.
    pub fn record_indexed(&self, rec: &mut Recorder, keys: &Buffer, vals: &Buffer, count_src: &Buffer, bits: u32) -> Result<Sorted> {
        self.record_values(rec, keys, vals, true, count_src, bits)
    }

    fn record_values(&self, rec: &mut Recorder, keys: &Buffer, vals: &Buffer, indexed: bool, count_src: &Buffer, bits: u32) -> Result<Sorted> {
        let setup = SortSetupPush { src: count_src.gpu(), state: self.state.gpu(), capacity: self.capacity, _pad: 0 };
        rec.dispatch(&setup, 1u32)?;
        // `new` sized the table for the serial layout on a CPU device, which texel_layout requires.
        if rec.texel_layout(&[keys, vals, &self.keys_scratch, &self.vals_scratch]) {
            debug_assert!(self.hist.size() >= serial_table_len(self.capacity) * 4);
            return self.record_serial(rec, keys, vals, indexed, bits);
        }
        let bufs = [(keys, vals), (&self.keys_scratch, &self.vals_scratch)];
        let passes = sort_passes(bits);
        for pass in 0..passes {
            let (src, dst) = (bufs[(pass % 2) as usize], bufs[((pass + 1) % 2) as usize]);
            let shift = pass * SORT_RADIX_BITS;
            let indexed = indexed && pass == 0;
            // Indexed, the values' fields name the keys (not read): no hazard on `vals`.
            let vals_in = if indexed { src.0 } else { src.1 };
            // Three dependent dispatches: every block's digit counts, one workgroup's scan of
            // the digit-major table (its length is the GPU's block count: no gaps to clear),
            // the stable scatter.
            let count = SortCountPush { keys: src.0.gpu(), state: self.state.gpu(), hist: self.hist.gpu(), shift, _pad: 0 };
            rec.dispatch_indirect(&count, &self.state, 8)?;
            rec.dispatch(&SortScanPush { state: self.state.gpu(), hist: self.hist.gpu() }, 1u32)?;
            let scatter = SortScatterPush {
                keys_in: src.0.gpu(),
                vals_in: vals_in.gpu(),
                keys_at: src.0.gpu(),
                vals_at: vals_in.gpu(),
                state: self.state.gpu(),
                hist: self.hist.gpu(),
                keys_out: dst.0.gpu(),
                vals_out: dst.1.gpu(),
                shift,
                // The last pass of a short key needs only its remaining bits.
                bits: (bits - shift).min(SORT_RADIX_BITS),
            };
            rec.dispatch_indirect_spec(&scatter, &SortScatterSpec { indexed }, &self.state, 8)?;
        }
        let (keys, vals) = bufs[(passes % 2) as usize];
        Ok(Sorted { keys: keys.clone(), vals: vals.clone(), state: self.state.clone() })
    }

    /// The serial layout's passes, in digits as wide as the capacity allows (`serial_digits`;
    /// the last takes what is left). One pass goes from the keys and values to the scratch's;
    /// more go from them to (key, value) pairs in one scratch buffer, between the two scratch
    /// buffers, and back to `keys` and `vals`.
    fn record_serial(&self, rec: &mut Recorder, keys: &Buffer, vals: &Buffer, indexed: bool, bits: u32) -> Result<Sorted> {
        let (passes, digit) = serial_digits(bits, self.capacity);
        let scratch = [&self.keys_scratch, &self.vals_scratch];
        for pass in 0..passes {
            let shift = pass * digit;
            let width = digit.min(bits - shift).max(1);
            // Indexed, the first pass's values' binding holds the keys (not read).
            let src = match pass {
                0 => Io::Split(keys, if indexed { keys } else { vals }),
                _ => Io::Pairs(scratch[((pass - 1) % 2) as usize]),
            };
            let dst = match (passes, pass) {
                (1, _) => Io::Split(scratch[0], scratch[1]),
                (_, p) if p + 1 == passes => Io::Split(keys, vals),
                (_, p) => Io::Pairs(scratch[(p % 2) as usize]),
            };
            self.record_serial_pass(rec, src, dst, indexed && pass == 0, shift, width)?;
        }
        let (k, v) = if passes == 1 { (&self.keys_scratch, &self.vals_scratch) } else { (keys, vals) };
        Ok(Sorted { keys: k.clone(), vals: v.clone(), state: self.state.clone() })
    }

    /// One pass in the serial layout over the `bits`-wide digit at `shift`: each segment's
    /// counts, one workgroup's scan of them into starts, each segment's stable scatter
    /// (`indexed`: with each key's index for its value).
    fn record_serial_pass(&self, rec: &mut Recorder, src: Io, dst: Io, indexed: bool, shift: u32, bits: u32) -> Result<()> {
        let (texels, in_pairs) = match src {
            Io::Split(k, v) => ([Texels::u32s(k), Texels::u32s(v)], false),
            // The values' binding is not read: the pairs' own buffer fills it.
            Io::Pairs(p) => ([Texels::uvec2s(p), Texels::u32s(p)], true),
        };
        let count = SortCountSerialPush { state: self.state.gpu(), hist: self.hist.gpu(), shift, bits };
        rec.dispatch_indirect_texels(&persona_kernels::SORT_COUNT_SERIAL, &count, &SortCountSerialSpec { in_pairs }, &texels[..1], &self.state, 32)?;
        let own = ((1u32 << bits) / 256).max(1);
        rec.dispatch_spec(&SortScanSerialPush { state: self.state.gpu(), hist: self.hist.gpu(), bits, _pad: 0 }, &SortScanSerialSpec { own }, 1u32)?;
        let (keys_out, vals_out, out_pairs) = match dst {
            Io::Split(k, v) => (k.gpu(), v.gpu(), false),
            Io::Pairs(p) => (p.gpu(), Default::default(), true),
        };
        let scatter = SortScatterSerialPush { state: self.state.gpu(), hist: self.hist.gpu(), keys_out, vals_out, shift, bits };
        rec.dispatch_indirect_texels(&persona_kernels::SORT_SCATTER_SERIAL, &scatter, &SortScatterSerialSpec { in_pairs, out_pairs, indexed }, &texels, &self.state, 32)
    }
}

/// The serial layout's counter table for a sort sized for `capacity` keys, in u32s: the most
/// segments `sort_setup` makes, each with the counters of the widest digit.
fn serial_table_len(capacity: u32) -> u64 {
    (1u64 << serial_digit_max(capacity)) * serial_segments_max(capacity) as u64
}

/// Sorts keys on the GPU with each one's index for its value (`RadixSort::record_indexed`) and
/// returns the sorted keys and values (for tests).
pub fn sort_indexed(dev: &Device, keys: &[u32], bits: u32) -> Result<(Vec<u32>, Vec<u32>)> {
    let n = keys.len() as u32;
    let kb = Buffer::from_slice(dev, "sort.keys", &keys.iter().copied().chain([u32::MAX]).collect::<Vec<_>>())?;
    // Values the sort must not read: any of them in the output is an error.
    let vb = Buffer::from_slice(dev, "sort.vals", &vec![u32::MAX; n as usize + 1])?;
    let nb = Buffer::from_slice(dev, "sort.count", &[n])?;
    let sort = RadixSort::new(dev, "sort", n.max(1))?;
    let mut rec = dev.recorder()?;
    let sorted = sort.record_indexed(&mut rec, &kb, &vb, &nb, bits)?;
    rec.submit()?;
    Ok((sorted.keys.read_vec(dev, n as usize)?, sorted.vals.read_vec(dev, n as usize)?))
}

/// Sorts pairs on the GPU and returns them (a convenience for tools and tests; a frame uses
/// `RadixSort::record`). Keys must be below `2^bits`.
pub fn sort_pairs(dev: &Device, keys: &[u32], vals: &[u32], bits: u32) -> Result<(Vec<u32>, Vec<u32>)> {
    sort_pairs_with_capacity(dev, keys, vals, bits, keys.len() as u32)
}

/// `sort_pairs` in a sort sized for `capacity >= keys.len()` pairs, as a frame sizes it.
pub fn sort_pairs_with_capacity(dev: &Device, keys: &[u32], vals: &[u32], bits: u32, capacity: u32) -> Result<(Vec<u32>, Vec<u32>)> {
    assert_eq!(keys.len(), vals.len());
    let n = keys.len() as u32;
    assert!(capacity >= n);
    let mut kv = keys.to_vec();
    kv.resize(capacity as usize, u32::MAX);
    let kb = Buffer::from_slice(dev, "sort.keys", &kv)?;
    let vb = Buffer::new(dev, "sort.vals", capacity as u64 * 4)?;
    vb.write(dev, 0, bytemuck::cast_slice(vals))?;
    let nb = Buffer::from_slice(dev, "sort.count", &[n])?;
    let sort = RadixSort::new(dev, "sort", capacity)?;
    let mut rec = dev.recorder()?;
    let sorted = sort.record(&mut rec, &kb, &vb, &nb, bits)?;
    rec.submit()?;
    Ok((sorted.keys.read_vec(dev, n as usize)?, sorted.vals.read_vec(dev, n as usize)?))
}
