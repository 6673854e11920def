//! Writes the Rust side of each kernel from its reflected SPIR-V: the push struct (GLSL member
//! names, typed buffer references, offsets asserted), the buffer-reference types with their
//! access, the specialization-constant struct, and the kernel's table entry.
use super::reflect::{Module, Ty};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Rust items shared by every kernel (buffer-reference types, structs), by name, so that two
/// kernels that disagree on one fail the build.
#[derive(Default)]
pub struct Shared {
    pub items: BTreeMap<String, String>,
}

impl Shared {
    fn add(&mut self, name: &str, text: String, origin: &str) {
        match self.items.get(name) {
            Some(old) if *old != text => panic!("{origin}: `{name}` differs from its definition in another kernel"),
            Some(_) => {}
            None => {
                self.items.insert(name.to_string(), text);
            }
        }
    }
}

pub fn camel(name: &str) -> String {
    name.split('_').map(|p| {
        let mut c = p.chars();
        c.next().map(|f| f.to_ascii_uppercase().to_string() + c.as_str()).unwrap_or_default()
    }).collect()
}

fn field(name: &str) -> String {
    const KEYWORDS: &[&str] = &["type", "ref", "in", "mod", "fn", "struct", "match", "loop", "move", "self", "use", "where", "box", "final"];
    if KEYWORDS.contains(&name) { format!("r#{name}") } else { name.to_string() }
}

/// Emits a struct (and what it refers to) into `shared`; returns whether it holds buffer references.
fn emit_struct(m: &Module, t: u32, rust_name: &str, shared: &mut Shared, origin: &str, doc: &str) -> bool {
    let Ty::Struct { members } = &m.types[&t] else { unreachable!() };
    let mut order: Vec<(u32, u32)> = (0..members.len() as u32).map(|i| (m.offsets.get(&(t, i)).copied().unwrap_or(0), i)).collect();
    order.sort();
    let mut body = String::new();
    let mut asserts = String::new();
    let mut visits = String::new();
    let mut at = 0u32;
    let mut gaps = 0;
    for (off, i) in order {
        let mt = members[i as usize];
        if off > at {
            writeln!(body, "    pub _gap{gaps}: [u8; {}],", off - at).unwrap();
            gaps += 1;
        }
        let name = m.member_names.get(&(t, i)).cloned().unwrap_or_else(|| format!("m{i}"));
        let fname = field(&name);
        let rty = m.rust(mt);
        match m.types[&mt].clone() {
            Ty::BufferRef { pointee } => {
                emit_buffer_ref(m, pointee, shared, origin);
                writeln!(visits, "        f(self.{fname}.0, {});", m.block_writes(pointee)).unwrap();
            }
            Ty::Struct { .. } => {
                if emit_struct(m, mt, &rty, shared, origin, "") {
                    writeln!(visits, "        self.{fname}.visit_buffers(f);").unwrap();
                }
            }
            _ => {}
        }
        writeln!(body, "    pub {fname}: {rty},").unwrap();
        writeln!(asserts, "    assert!(core::mem::offset_of!({rust_name}, {fname}) == {off});").unwrap();
        at = off + m.size(mt);
    }
    let size = m.size(t);
    // Tail room so that the Rust struct has no implicit padding (it must be Pod).
    let align = if members.iter().any(|&mt| align_of(m, mt) == 8) { 8 } else { 4 };
    let rounded = size.next_multiple_of(align);
    if rounded > size {
        writeln!(body, "    pub _tail: [u8; {}],", rounded - size).unwrap();
    }
    let has_refs = !visits.is_empty();
    let mut text = String::new();
    if !doc.is_empty() {
        writeln!(text, "/// {doc}").unwrap();
    }
    writeln!(text, "#[repr(C)]\n#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]\npub struct {rust_name} {{\n{body}}}").unwrap();
    writeln!(text, "const _: () = {{\n{asserts}    assert!(core::mem::size_of::<{rust_name}>() == {rounded});\n}};").unwrap();
    if has_refs {
        writeln!(text, "impl {rust_name} {{\n    /// Calls `f(address, writes)` for every buffer reference, with the access the shader declares.\n    pub fn visit_buffers(&self, f: &mut dyn FnMut(u64, bool)) {{\n{visits}    }}\n}}").unwrap();
    }
    shared.add(rust_name, text, origin);
    has_refs
}

fn align_of(m: &Module, t: u32) -> u32 {
    match &m.types[&t] {
        Ty::Int { width: 64, .. } | Ty::BufferRef { .. } => 8,
        Ty::Vector { elem, .. } | Ty::Array { elem, .. } => align_of(m, *elem),
        Ty::Struct { members } => members.iter().map(|&x| align_of(m, x)).max().unwrap_or(4),
        _ => 4,
    }
}

fn emit_buffer_ref(m: &Module, block: u32, shared: &mut Shared, origin: &str) {
    let name = m.name(block);
    let writes = m.block_writes(block);
    let elem = m.block_elem(block);
    if let Ty::Struct { .. } = m.types[&elem] {
        emit_struct(m, elem, &m.name(elem), shared, origin, "A struct the kernels read from a buffer (scalar layout).");
    }
    let access = if writes { "the kernels may write it" } else { "read-only in every kernel (`readonly`)" };
    let text = format!(
        "/// Device address of a `{name}` buffer ({access}).\n#[repr(transparent)]\n#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]\npub struct {name}(pub u64);\nimpl crate::BufferRef for {name} {{\n    type Elem = {};\n    const WRITES: bool = {writes};\n    fn from_address(address: u64) -> Self {{ Self(address) }}\n    fn address(self) -> u64 {{ self.0 }}\n}}\n",
        m.rust(elem)
    );
    shared.add(&name, text, origin);
}

/// The generated Rust of one kernel (plus shared items); `push_type` is the struct a variant
/// reuses. Returns (kernel entry text, push struct name, push layout text for variant checks).
pub fn kernel(m: &Module, name: &str, variant_of: Option<&str>, spirv_path: &str, items: (Option<u32>, Option<u32>), shared: &mut Shared) -> (String, String) {
    let id = name.to_uppercase();
    let base = variant_of.unwrap_or(name);
    let push_name = format!("{}Push", camel(base));
    let spec_name = format!("{}Spec", camel(base));
    let mut out = String::new();
    let push_size = m.push_block.map_or(0, |b| m.size(b));
    let mut layout = String::new();
    if let Some(block) = m.push_block {
        let mut tmp = Shared::default();
        emit_struct(m, block, &push_name, &mut tmp, name, "");
        layout = tmp.items[&push_name].clone();
        if variant_of.is_none() {
            let has_refs = emit_struct(m, block, &push_name, shared, name, &format!("Push constants of `{name}` (generated from its SPIR-V)."));
            let visit = if has_refs { "self.visit_buffers(f)" } else { "let _ = f;" };
            writeln!(out, "impl crate::Push for {push_name} {{\n    const KERNEL: crate::Kernel = {id};\n    type Spec = {};\n    fn buffers(&self, f: &mut dyn FnMut(u64, bool)) {{ {visit} }}\n}}",
                if m.spec.is_empty() { "crate::NoSpec".to_string() } else { spec_name.clone() }).unwrap();
        }
    }
    if !m.spec.is_empty() && variant_of.is_none() {
        let mut fields = String::new();
        let mut defaults = String::new();
        let mut values = String::new();
        for s in &m.spec {
            let f = field(&s.name.to_lowercase());
            if s.is_bool {
                writeln!(fields, "    pub {f}: bool,").unwrap();
                writeln!(defaults, "            {f}: {},", s.default != 0).unwrap();
                writeln!(values, "(({}), self.{f} as u32),", s.id).unwrap();
            } else {
                writeln!(fields, "    pub {f}: u32,").unwrap();
                writeln!(defaults, "            {f}: {},", s.default).unwrap();
                writeln!(values, "(({}), self.{f}),", s.id).unwrap();
            }
        }
        writeln!(out, "/// Specialization constants of `{name}` (GLSL `constant_id`s, with the shader's defaults).\n#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]\npub struct {spec_name} {{\n{fields}}}\nimpl Default for {spec_name} {{\n    fn default() -> Self {{\n        Self {{\n{defaults}        }}\n    }}\n}}\nimpl crate::Spec for {spec_name} {{\n    fn values(&self) -> Vec<(u32, u32)> {{ vec![{values}] }}\n}}").unwrap();
    }
    let local = m.local_size;
    let per_group = match items {
        (Some(x), y) => [x, y.unwrap_or(1)],
        (None, _) if local[1] > 1 => [local[0], local[1]],
        (None, _) => [local[0] * local[2], 1],
    };
    let push_type = if m.push_block.is_some() { push_name.clone() } else { String::new() };
    writeln!(out, "/// `glsl/{base}.comp`{}.\npub const {id}: crate::Kernel = crate::Kernel {{ name: {name:?}, spirv: include_bytes!({spirv_path:?}), push_size: {push_size}, push_type: {push_type:?}, local_size: {local:?}, items_per_group: {per_group:?}, uniform_buffers: {}, storage_images: {}, texel_buffers: {} }};",
        if variant_of.is_some() { " built with a macro defined" } else { "" }, m.uniform_buffers, m.storage_images, m.texel_buffers).unwrap();
    (out, layout)
}
