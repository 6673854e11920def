//! CPU twin of the radix sort (`sort_count`, `sort_scan`, `sort_scatter`): 8-bit digits,
//! stable, the same passes the GPU runs.
use crate::consts::{SORT_BINS, SORT_RADIX_BITS};

/// Passes needed for keys below `2^bits`.
pub fn sort_passes(bits: u32) -> u32 {
    bits.div_ceil(SORT_RADIX_BITS).max(1)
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
