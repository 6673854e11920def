//! Reads what the Rust side must agree with out of a kernel's SPIR-V: the push-constant block
//! (member names, types, offsets), the buffer-reference blocks it points to and whether the
//! shader may write them, specialization constants, the workgroup size and the uniform buffers.
//! Names come from an unoptimised build (the optimiser strips them).
use std::collections::HashMap;

#[derive(Clone, Debug, PartialEq)]
pub enum Ty {
    Int { width: u32, signed: bool },
    Float { width: u32 },
    Bool,
    Vector { elem: u32, n: u32 },
    Array { elem: u32, len: u32 },
    RuntimeArray { elem: u32 },
    Struct { members: Vec<u32> },
    /// A PhysicalStorageBuffer pointer to the given block.
    BufferRef { pointee: u32 },
    Other,
}

pub struct SpecConst {
    pub id: u32,
    pub name: String,
    pub default: u32,
    pub is_bool: bool,
}

pub struct Module {
    pub names: HashMap<u32, String>,
    pub member_names: HashMap<(u32, u32), String>,
    pub types: HashMap<u32, Ty>,
    pub offsets: HashMap<(u32, u32), u32>,
    pub non_writable: HashMap<(u32, u32), bool>,
    pub push_block: Option<u32>,
    pub spec: Vec<SpecConst>,
    pub local_size: [u32; 3],
    pub uniform_buffers: u32,
    /// Storage images at set 0 (after any uniform buffers).
    pub storage_images: u32,
    /// Uniform texel buffers (`samplerBuffer` or `textureBuffer`) at set 0 (after the images).
    pub texel_buffers: u32,
}

pub fn parse(w: &[u32]) -> Module {
    let mut m = Module {
        names: HashMap::new(),
        member_names: HashMap::new(),
        types: HashMap::new(),
        offsets: HashMap::new(),
        non_writable: HashMap::new(),
        push_block: None,
        spec: Vec::new(),
        local_size: [0; 3],
        uniform_buffers: 0,
        storage_images: 0,
        texel_buffers: 0,
    };
    let mut images: HashMap<u32, (u32, u32)> = HashMap::new(); // OpTypeImage -> (dim, sampled)
    let mut sampled_images: HashMap<u32, u32> = HashMap::new(); // OpTypeSampledImage -> image
    let mut uniform_constants: Vec<u32> = Vec::new(); // pointer types of UniformConstant variables
    let mut constants: HashMap<u32, u32> = HashMap::new();
    let mut spec_ids: HashMap<u32, u32> = HashMap::new();
    let mut spec_vals: Vec<(u32, u32, bool)> = Vec::new(); // (result id, default, bool)
    let mut pointers: HashMap<u32, (u32, u32)> = HashMap::new(); // id -> (storage, pointee)
    let mut arrays: Vec<(u32, u32, u32)> = Vec::new(); // (id, elem, length id)
    let mut push_var = None;
    let mut i = 5;
    while i < w.len() {
        let (n, op) = ((w[i] >> 16) as usize, w[i] & 0xffff);
        let a = &w[i + 1..i + n.max(1)];
        match op {
            5 => { m.names.insert(a[0], string(&a[1..])); }
            6 => { m.member_names.insert((a[0], a[1]), string(&a[2..])); }
            16 if a[1] == 17 => m.local_size = [a[2], a[3], a[4]],
            20 => { m.types.insert(a[0], Ty::Bool); }
            21 => { m.types.insert(a[0], Ty::Int { width: a[1], signed: a[2] == 1 }); }
            22 => { m.types.insert(a[0], Ty::Float { width: a[1] }); }
            23 => { m.types.insert(a[0], Ty::Vector { elem: a[1], n: a[2] }); }
            28 => arrays.push((a[0], a[1], a[2])),
            29 => { m.types.insert(a[0], Ty::RuntimeArray { elem: a[1] }); }
            30 => { m.types.insert(a[0], Ty::Struct { members: a[1..].to_vec() }); }
            32 => { pointers.insert(a[0], (a[1], a[2])); }
            43 => { constants.insert(a[1], a[2]); }
            48 => spec_vals.push((a[1], 1, true)),
            49 => spec_vals.push((a[1], 0, true)),
            50 => spec_vals.push((a[1], a[2], false)),
            59 if a[2] == 9 => push_var = Some(a[0]),
            59 if a[2] == 2 => m.uniform_buffers += 1,
            59 if a[2] == 0 => uniform_constants.push(a[0]),
            25 => { images.insert(a[0], (a[2], a[6])); } // OpTypeImage
            27 => { sampled_images.insert(a[0], a[1]); } // OpTypeSampledImage
            71 if a[1] == 1 => { spec_ids.insert(a[0], a[2]); }
            72 if a[2] == 35 => { m.offsets.insert((a[0], a[1]), a[3]); }
            72 if a[2] == 24 => { m.non_writable.insert((a[0], a[1]), true); }
            _ => {}
        }
        i += n.max(1);
    }
    // What each UniformConstant variable points at: (dim, sampled) of its image.
    let kinds: Vec<(u32, u32)> = uniform_constants
        .iter()
        .filter_map(|t| pointers.get(t))
        .filter_map(|(_, p)| images.get(p).or_else(|| sampled_images.get(p).and_then(|i| images.get(i))).copied())
        .collect();
    m.storage_images = kinds.iter().filter(|k| k.1 == 2).count() as u32;
    m.texel_buffers = kinds.iter().filter(|k| **k == (5, 1)).count() as u32;
    assert_eq!(m.storage_images + m.texel_buffers, kinds.len() as u32, "only storage images and uniform texel buffers are bound");
    for (id, elem, len) in arrays {
        // A length from a specialization constant (a shared array) never reaches a push block.
        let ty = constants.get(&len).map_or(Ty::Other, |&len| Ty::Array { elem, len });
        m.types.insert(id, ty);
    }
    for (&id, &(storage, pointee)) in &pointers {
        if storage == 5349 {
            m.types.insert(id, Ty::BufferRef { pointee });
        } else {
            m.types.entry(id).or_insert(Ty::Other);
        }
    }
    if let Some(v) = push_var {
        // The variable's type is a PushConstant pointer to the block.
        m.push_block = pointers.get(&v).map(|&(_, t)| t);
    }
    for (id, default, is_bool) in spec_vals {
        if let Some(&sid) = spec_ids.get(&id) {
            let name = m.names.get(&id).cloned().unwrap_or_else(|| format!("spec{sid}"));
            m.spec.push(SpecConst { id: sid, name, default, is_bool });
        }
    }
    m.spec.sort_by_key(|s| s.id);
    m
}

fn string(words: &[u32]) -> String {
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).take_while(|&b| b != 0).collect();
    String::from_utf8(bytes).unwrap()
}

impl Module {
    pub fn name(&self, id: u32) -> String {
        self.names.get(&id).cloned().unwrap_or_else(|| format!("T{id}"))
    }

    /// Byte size of a type in the scalar layout (every block here is scalar).
    pub fn size(&self, t: u32) -> u32 {
        match &self.types[&t] {
            Ty::Int { width, .. } | Ty::Float { width } => width / 8,
            Ty::Bool => 4,
            Ty::Vector { elem, n } => self.size(*elem) * n,
            Ty::Array { elem, len } => self.size(*elem) * len,
            Ty::BufferRef { .. } => 8,
            Ty::Struct { members } => (0..members.len() as u32)
                .map(|i| self.offsets.get(&(t, i)).copied().unwrap_or(0) + self.size(members[i as usize]))
                .max()
                .unwrap_or(0),
            Ty::RuntimeArray { .. } | Ty::Other => 0,
        }
    }

    /// The Rust spelling of a type.
    pub fn rust(&self, t: u32) -> String {
        match &self.types[&t] {
            Ty::Int { width: 32, signed: false } => "u32".into(),
            Ty::Int { width: 32, signed: true } => "i32".into(),
            Ty::Int { width: 64, signed: false } => "u64".into(),
            Ty::Int { width: 64, signed: true } => "i64".into(),
            Ty::Float { width: 32 } => "f32".into(),
            Ty::Bool => "u32".into(),
            Ty::Vector { elem, n } => format!("[{}; {n}]", self.rust(*elem)),
            Ty::Array { elem, len } => format!("[{}; {len}]", self.rust(*elem)),
            Ty::Struct { .. } => self.name(t),
            Ty::BufferRef { pointee } => self.name(*pointee),
            other => panic!("no Rust type for {other:?}"),
        }
    }

    /// Whether the shader may write through a buffer reference to this block (a block is
    /// read-only when every member is `readonly`).
    pub fn block_writes(&self, block: u32) -> bool {
        let Ty::Struct { members } = &self.types[&block] else { return true };
        (0..members.len() as u32).any(|i| !self.non_writable.get(&(block, i)).copied().unwrap_or(false))
    }

    /// The element type of a buffer-reference block: its runtime array's element, or its one
    /// member.
    pub fn block_elem(&self, block: u32) -> u32 {
        let Ty::Struct { members } = &self.types[&block] else { panic!("buffer reference to a non-block") };
        match &self.types[&members[0]] {
            Ty::RuntimeArray { elem } => *elem,
            _ => members[0],
        }
    }
}

/// For each push-constant member, whether the kernel stores through it (plain or atomic),
/// found in the (optimised, inlined) SPIR-V by following the pointer loaded from the member.
pub fn written_push_members(w: &[u32]) -> std::collections::HashSet<u32> {
    use std::collections::{HashMap, HashSet};
    let mut push_var = None;
    let mut constants: HashMap<u32, u32> = HashMap::new();
    let mut insts: Vec<(u32, &[u32])> = Vec::new();
    let mut i = 5;
    while i < w.len() {
        let (n, op) = ((w[i] >> 16) as usize, w[i] & 0xffff);
        let a = &w[i + 1..i + n.max(1)];
        if op == 59 && a[2] == 9 {
            push_var = Some(a[1]);
        }
        if op == 43 {
            constants.insert(a[1], a[2]);
        }
        insts.push((op, a));
        i += n.max(1);
    }
    let Some(pv) = push_var else { return HashSet::new() };
    let mut member_ptr: HashMap<u32, u32> = HashMap::new(); // access chain into the block -> member
    let mut derived: HashMap<u32, HashSet<u32>> = HashMap::new(); // pointer value -> members
    let mut written = HashSet::new();
    loop {
        let before = derived.values().map(|s| s.len()).sum::<usize>() + member_ptr.len();
        for &(op, a) in &insts {
            match op {
                65 | 66 if a[2] == pv && a.len() > 3 => {
                    if let Some(&k) = constants.get(&a[3]) {
                        member_ptr.insert(a[1], k);
                    }
                }
                61 => {
                    if let Some(&k) = member_ptr.get(&a[2]) {
                        derived.entry(a[1]).or_default().insert(k);
                    }
                    let from = derived.get(&a[2]).cloned();
                    let _ = from; // a load *through* a buffer pointer yields data, not a pointer
                }
                // access chains, copies, bitcasts, pointer <-> integer conversions
                65 | 66 | 67 | 70 | 83 | 117 | 120 | 124 => {
                    if let Some(s) = derived.get(&a[2]).cloned() {
                        derived.entry(a[1]).or_default().extend(s);
                    }
                }
                128 | 130 => {
                    // address arithmetic: an integer derived from a buffer's address
                    for x in [a[2], a[3]] {
                        if let Some(s) = derived.get(&x).cloned() {
                            derived.entry(a[1]).or_default().extend(s);
                        }
                    }
                }
                169 => {
                    for x in [a[3], a[4]] {
                        if let Some(s) = derived.get(&x).cloned() {
                            derived.entry(a[1]).or_default().extend(s);
                        }
                    }
                }
                245 => {
                    for x in a[2..].iter().step_by(2) {
                        if let Some(s) = derived.get(x).cloned() {
                            derived.entry(a[1]).or_default().extend(s);
                        }
                    }
                }
                _ => {}
            }
        }
        if derived.values().map(|s| s.len()).sum::<usize>() + member_ptr.len() == before {
            break;
        }
    }
    for &(op, a) in &insts {
        let target = match op {
            62 | 63 | 228 => Some(a[0]),                                     // OpStore, OpCopyMemory, OpAtomicStore
            229..=242 | 5614 | 5615 | 6035 => Some(a[2]),                   // atomics (incl. float add/min/max)
            _ => None,
        };
        if let Some(s) = target.and_then(|t| derived.get(&t)) {
            written.extend(s.iter().copied());
        }
    }
    written
}
