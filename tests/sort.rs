//! The GPU radix sort against a stable CPU sort: random, all-equal, sorted and reversed keys,
//! sizes 0, 1, 2^k +- 1 and 10 million, in both layouts (a CPU device's serial passes and the
//! GPU's block passes); the CPU twins against `sort_by_key`.
use persona_engine::kernels::cpu::sort::{exclusive_scan, radix_sort, serial_digits, serial_pass, serial_segment, serial_segments_max};
use persona_engine::passes::sort::{sort_indexed, sort_pairs, sort_pairs_with_capacity, Scan};
use persona_engine::{Buffer, Device};
use persona_tests::{assert_clean, device, layouts, Rng};

fn expected(keys: &[u32]) -> (Vec<u32>, Vec<u32>) {
    let mut idx: Vec<u32> = (0..keys.len() as u32).collect();
    idx.sort_by_key(|&i| keys[i as usize]); // stable
    (idx.iter().map(|&i| keys[i as usize]).collect(), idx)
}

fn check(dev: &persona_engine::Device, keys: &[u32], bits: u32, what: &str) {
    let vals: Vec<u32> = (0..keys.len() as u32).collect();
    let (k, v) = sort_pairs(dev, keys, &vals, bits).unwrap();
    let (ek, ev) = expected(keys);
    assert!(k == ek, "{what}: keys out of order (n = {})", keys.len());
    assert!(v == ev, "{what}: values not stable (n = {})", keys.len());
    // The same sort with the indices made by its first pass (a frame's depth and tile sorts).
    let (k, v) = sort_indexed(dev, keys, bits).unwrap();
    assert!(k == ek && v == ev, "{what}: indexed sort (n = {})", keys.len());
}

#[test]
fn sorts_like_a_stable_cpu_sort() {
    for dev in layouts() {
        sorts_like_a_stable_cpu_sort_on(&dev);
    }
}

fn sorts_like_a_stable_cpu_sort_on(dev: &Device) {
    let what = if dev.info().cpu_layouts { "serial" } else { "block" };
    let mut rng = Rng::new(7);
    let mut sizes = vec![0usize, 1, 2, 3, 255, 4095, 4096, 4097];
    for k in [13, 16, 17] {
        sizes.extend([(1usize << k) - 1, (1 << k) + 1]);
    }
    for &n in &sizes {
        for bits in [4u32, 10, 21, 32] {
            let mask = if bits == 32 { u32::MAX } else { (1 << bits) - 1 };
            let random: Vec<u32> = (0..n).map(|_| rng.u32() & mask).collect();
            check(dev, &random, bits, &format!("{what}: random {bits}-bit"));
        }
        check(dev, &vec![5u32; n], 32, &format!("{what}: all equal"));
        let sorted: Vec<u32> = (0..n as u32).collect();
        check(dev, &sorted, 32, &format!("{what}: sorted"));
        let reversed: Vec<u32> = (0..n as u32).rev().collect();
        check(dev, &reversed, 32, &format!("{what}: reversed"));
    }
    assert_clean(dev);
}

#[test]
fn sorts_a_gpu_count_below_capacity() {
    // A frame's sort is sized ahead and sorts however many keys the GPU produced; 3 million
    // keys make the serial layout's segments longer than the shortest, and a capacity of 8
    // million gives it 11-bit digits (21 bits in two passes, 10 bits in one) over a count
    // that leaves its segments short.
    for dev in layouts() {
        let mut rng = Rng::new(9);
        for (n, capacity) in [(0usize, 5000u32), (465, 65536), (5000, 70_000), (100_000, 1 << 20), (3_000_000, 3_000_001), (200_000, 8_000_000)] {
            for bits in [5u32, 10, 21, 32] {
                let mask = if bits == 32 { u32::MAX } else { (1 << bits) - 1 };
                let keys: Vec<u32> = (0..n).map(|_| rng.u32() & mask).collect();
                let vals: Vec<u32> = (0..n as u32).collect();
                let (k, v) = sort_pairs_with_capacity(&dev, &keys, &vals, bits, capacity).unwrap();
                let (ek, ev) = expected(&keys);
                assert!(k == ek && v == ev, "n {n} capacity {capacity} bits {bits} (cpu layouts: {})", dev.info().cpu_layouts);
            }
        }
        assert_clean(&dev);
    }
}

#[test]
fn sorts_ten_million_keys() {
    let mut rng = Rng::new(11);
    let keys: Vec<u32> = (0..10_000_000).map(|_| rng.u32()).collect();
    for dev in layouts() {
        check(&dev, &keys, 32, &format!("10M random (cpu layouts: {})", dev.info().cpu_layouts));
        assert_clean(&dev);
    }
}

#[test]
fn serial_digits_widen_with_the_capacity() {
    // Short sorts keep 8-bit digits (the counter table stays small against the keys); ten
    // million keys take three passes of 11, 11 and 10 bits.
    assert_eq!(serial_digits(32, 167_000), (4, 8));
    assert_eq!(serial_digits(32, 3_000_000), (4, 8));
    assert_eq!(serial_digits(32, 10_000_000), (3, 11));
    assert_eq!(serial_digits(10, 10_000_000), (1, 10));
    assert_eq!(serial_digits(21, 8_000_000), (2, 11));
    assert_eq!(serial_digits(1, 100), (1, 1));
    // sort_setup never makes more segments than the table holds.
    for count in [0u32, 1, 1023, 1025, 262_144, 262_145, 3_000_000, 8_388_608, 8_388_609, 33_554_432] {
        let len = serial_segment(count);
        assert!(count.div_ceil(len) <= serial_segments_max(count), "{count} keys");
        assert!(len + 2048 < 65_535, "{count} keys: an invocation's loops");
    }
}

#[test]
fn serial_twin_is_a_stable_sort() {
    // Segment lengths that leave a short last segment, one segment, and sort_setup's choice.
    let mut rng = Rng::new(13);
    for n in [0usize, 1, 1000, 5000, 70_000] {
        let keys0: Vec<u32> = (0..n).map(|_| rng.u32() & 0xfff).collect();
        let (ek, ev) = expected(&keys0);
        for len in [1u32, 7, 1024, serial_segment(n as u32)] {
            let (mut keys, mut vals) = (keys0.clone(), (0..n as u32).collect::<Vec<u32>>());
            for shift in [0u32, 8] {
                (keys, vals) = serial_pass(&keys, &vals, shift, 8, len);
            }
            let (mut k2, mut v2) = (keys0.clone(), (0..n as u32).collect::<Vec<u32>>());
            for (shift, bits) in [(0u32, 1u32), (1, 11)] {
                (k2, v2) = serial_pass(&k2, &v2, shift, bits, len);
            }
            assert!(k2 == ek && v2 == ev, "n {n} segment {len}, digits of 1 and 11 bits");
            assert!(keys == ek && vals == ev, "n {n} segment {len}");
        }
    }
}

#[test]
fn cpu_twin_is_a_stable_sort() {
    let mut rng = Rng::new(3);
    for n in [0usize, 1, 100, 5000] {
        let mut keys: Vec<u32> = (0..n).map(|_| rng.u32() & 0xfff).collect();
        let (ek, ev) = expected(&keys);
        let mut vals: Vec<u32> = (0..n as u32).collect();
        radix_sort(&mut keys, &mut vals, 12);
        assert_eq!(keys, ek);
        assert_eq!(vals, ev);
    }
}

#[test]
fn scan_matches_cpu_at_every_level() {
    let dev = device();
    let mut rng = Rng::new(5);
    for n in [0u32, 1, 4095, 4096, 4097, 100_000, 16_777_217] {
        let data: Vec<u32> = (0..n).map(|_| rng.u32() % 7).collect();
        let buf = Buffer::from_slice(&dev, "scan.data", &data).unwrap();
        let scan = Scan::new(&dev, "scan", n).unwrap();
        let mut rec = dev.recorder().unwrap();
        scan.record(&mut rec, &buf).unwrap();
        rec.submit().unwrap();
        let mut want = data.clone();
        let total = exclusive_scan(&mut want);
        assert!(buf.read_vec::<u32>(&dev, n as usize).unwrap() == want, "scan of {n}");
        assert_eq!(scan.total().read_vec::<u32>(&dev, 1).unwrap()[0], total, "total of {n}");
    }
    assert_clean(&dev);
}
