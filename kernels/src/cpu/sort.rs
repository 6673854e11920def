//! CPU twin of the radix sort (`sort_count`, `sort_scan`, `sort_scatter`): 8-bit digits,
//! stable, the same passes the GPU runs; `serial_pass` is the serial layout's pass
//! (`sort_setup`'s segments, `sort_count_serial`, `sort_scan_serial`, `sort_scatter_serial`).
use crate::consts::{SORT_BINS, SORT_RADIX_BITS, SORT_SEGMENTS, SORT_SEG_MAX, SORT_SEG_MIN, SORT_SERIAL_BITS};

/// Passes needed for keys below `2^bits`.
pub fn sort_passes(bits: u32) -> u32 {
    bits.div_ceil(SORT_RADIX_BITS).max(1)
}

/// The most segments `sort_setup` makes of at most `capacity` keys: segments of SORT_SEG_MIN
/// keys up to SORT_SEGMENTS of them, about SORT_SEGMENTS between, of SORT_SEG_MAX keys past.
pub fn serial_segments_max(capacity: u32) -> u32 {
    capacity.div_ceil(SORT_SEG_MIN).min(SORT_SEGMENTS.max(capacity.div_ceil(SORT_SEG_MAX))).max(1)
}

/// The widest digit the serial layout takes in a sort sized for `capacity` keys: as wide as
/// keeps a segment's 2^bits counters within an eighth of its keys (the scan walks every
/// counter, on one workgroup), from 8 bits up to SORT_SERIAL_BITS (11: 10 million keys).
pub fn serial_digit_max(capacity: u32) -> u32 {
    (serial_segment(capacity) / 8).max(1).ilog2().clamp(SORT_RADIX_BITS, SORT_SERIAL_BITS)
}

/// The serial layout's passes for keys below `2^bits` in a sort sized for `capacity` keys: how
/// many, and the width of each digit but the last (which takes what is left): as few passes as
/// digits of `serial_digit_max` allow, the bits shared evenly (32 bits at 10 million: 11, 11,
/// 10; 10 bits there: one pass of 10).
pub fn serial_digits(bits: u32, capacity: u32) -> (u32, u32) {
    let passes = bits.div_ceil(serial_digit_max(capacity)).max(1);
    (passes, bits.div_ceil(passes).max(1))
}

/// Stable sort of (key, value) pairs on the low `bits` bits of the keys.
pub fn radix_sort(keys: &mut Vec<u32>, vals: &mut Vec<u32>, bits: u32) {
    let n = keys.len();
    let mut keys_out = vec![0u32; n];
    let mut vals_out = vec![0u32; n];
    for pass in 0..sort_passes(bits) {
        let shift = pass * SORT_RADIX_BITS;
        // sort_count over the whole input, then the exclusive scan of the digit-major histogram.
        let mut start = [0usize; SORT_BINS as usize];
        for &k in keys.iter() {
            start[((k >> shift) & (SORT_BINS - 1)) as usize] += 1;
        }
        let mut s = 0;
        for c in start.iter_mut() {
            let x = *c;
            *c = s;
            s += x;
        }
        // sort_scatter: equal digits keep their input order.
        for i in 0..n {
            let d = ((keys[i] >> shift) & (SORT_BINS - 1)) as usize;
            keys_out[start[d]] = keys[i];
            vals_out[start[d]] = vals[i];
            start[d] += 1;
        }
        std::mem::swap(keys, &mut keys_out);
        std::mem::swap(vals, &mut vals_out);
    }
}

/// The serial layout's segment length for `count` keys (`sort_setup`).
pub fn serial_segment(count: u32) -> u32 {
    count.div_ceil(SORT_SEGMENTS).clamp(SORT_SEG_MIN, SORT_SEG_MAX)
}

/// One stable pass over the `bits`-wide digit at `shift` in the serial layout, with segments
/// of `len` keys: each segment's counts, their digit-major scan into starts, each segment's
/// walk in order.
pub fn serial_pass(keys: &[u32], vals: &[u32], shift: u32, bits: u32, len: u32) -> (Vec<u32>, Vec<u32>) {
    assert!((1..=SORT_SERIAL_BITS).contains(&bits));
    let count = keys.len();
    let len = len as usize;
    let segments = count.div_ceil(len);
    let bins = 1usize << bits;
    let digit = |k: u32| ((k >> shift) as usize) & (bins - 1);
    // sort_count_serial: hist[segment * 2^bits + digit].
    let mut hist = vec![0u32; segments * bins];
    for seg in 0..segments {
        for &k in &keys[seg * len..((seg + 1) * len).min(count)] {
            hist[seg * bins + digit(k)] += 1;
        }
    }
    // sort_scan_serial: digit d's total, the digits' exclusive scan, then the running starts.
    let mut start = vec![0u32; bins];
    for (d, s) in start.iter_mut().enumerate() {
        *s = (0..segments).map(|g| hist[g * bins + d]).sum();
    }
    exclusive_scan(&mut start);
    for (d, &s) in start.iter().enumerate() {
        let mut run = s;
        for g in 0..segments {
            let x = hist[g * bins + d];
            hist[g * bins + d] = run;
            run += x;
        }
    }
    // sort_scatter_serial.
    let (mut keys_out, mut vals_out) = (vec![0u32; count], vec![0u32; count]);
    for seg in 0..segments {
        for i in seg * len..((seg + 1) * len).min(count) {
            let c = seg * bins + digit(keys[i]);
            let dst = hist[c] as usize;
            hist[c] += 1;
            keys_out[dst] = keys[i];
            vals_out[dst] = vals[i];
        }
    }
    (keys_out, vals_out)
}

/// Exclusive prefix sum (twin of `scan_blocks` + `scan_add`); returns the total.
pub fn exclusive_scan(data: &mut [u32]) -> u32 {
    let mut s = 0u32;
    for x in data.iter_mut() {
        let v = *x;
        *x = s;
        s = s.wrapping_add(v);
    }
    s
}
