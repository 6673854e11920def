//! Compiles every `glsl/*.comp` to SPIR-V and generates the Rust side of each kernel from the
//! SPIR-V (`build/reflect.rs`, `build/gen.rs`): push structs with the GLSL member names and
//! typed buffer references, specialization-constant structs, workgroup size, items per
//! workgroup (a kernel's `const uint ITEMS_PER_GROUP`), and the `const uint` values of the GLSL
//! sources (`build/consts.rs`). A shader change that the Rust side does not follow fails to
//! compile.
use glslang_link as _;
use std::collections::BTreeMap;
use std::{fmt::Write as _, fs, path::PathBuf};

#[path = "build/consts.rs"]
mod consts;
#[path = "build/gen.rs"]
mod gen;
#[path = "build/reflect.rs"]
mod reflect;

/// Extra builds of a kernel with macros defined: (kernel, variant name, macros joined by commas).
const VARIANTS: &[(&str, &str, &str)] = &[
    ("rasterize_fwd", "rasterize_fwd_texels", "TEXELS"),
    ("blur", "blur_texels", "TEXELS"),
    ("l1_loss", "l1_loss_texels", "TEXELS"),
    ("ssim_stats_x", "ssim_stats_x_texels", "TEXELS"),
    ("ssim_map_y", "ssim_map_y_texels", "TEXELS"),
    ("ssim_grad_y", "ssim_grad_y_texels", "TEXELS"),
    ("tv_loss", "tv_loss_texels", "TEXELS"),
    ("normal_loss", "normal_loss_texels", "TEXELS"),
    ("depth_silog", "depth_silog_texels", "TEXELS"),
    ("project_fwd", "project_fwd_texels", "TEXELS"),
    ("gather_counts", "gather_counts_texels", "TEXELS"),
    ("emit_isects", "emit_isects_texels", "TEXELS"),
    ("isect_gaussians", "isect_gaussians_texels", "TEXELS"),
    ("tile_ranges", "tile_ranges_texels", "TEXELS"),
    ("composite_over", "composite_over_texels", "TEXELS"),
    ("seam_images", "seam_images_texels", "TEXELS"),
    ("project_bwd", "project_bwd_texels", "TEXELS"),
    ("adam_step", "adam_step_texels", "TEXELS"),
    ("add_vectors", "add_vectors_texels", "TEXELS"),
    ("activate_fwd", "activate_fwd_texels", "TEXELS"),
    ("activate_bwd", "activate_bwd_texels", "TEXELS"),
    ("reduce_sum", "reduce_sum_texels", "TEXELS"),
    ("lbs_fwd", "lbs_fwd_texels", "TEXELS"),
    ("lbs_bwd", "lbs_bwd_texels", "TEXELS"),
    ("lbs_bwd_transforms", "lbs_bwd_transforms_texels", "TEXELS"),
    ("mesh_mask", "mesh_mask_texels", "TEXELS"),
    ("mesh_mask_setup", "mesh_mask_setup_texels", "TEXELS"),
    ("laplacian_reg", "laplacian_reg_texels", "TEXELS"),
    ("laplacian_reg_bwd", "laplacian_reg_bwd_texels", "TEXELS"),
    ("normals_fwd_faces", "normals_fwd_faces_texels", "TEXELS"),
    ("normals_fwd", "normals_fwd_texels", "TEXELS"),
    ("pack_features", "pack_features_texels", "TEXELS"),
    ("unpack_features_bwd", "unpack_features_bwd_texels", "TEXELS"),
    ("normals_bwd_faces", "normals_bwd_faces_texels", "TEXELS"),
    ("normals_bwd_verts", "normals_bwd_verts_texels", "TEXELS"),
    ("rasterize_bwd", "rasterize_bwd_cas", "NO_FLOAT_ATOMICS"),
    ("rasterize_bwd", "rasterize_bwd_wide", "WIDE"),
    ("rasterize_bwd_blocks", "rasterize_bwd_blocks_cas", "NO_FLOAT_ATOMICS"),
    ("deform_bwd", "deform_bwd_cas", "NO_FLOAT_ATOMICS"),
    ("deform_bwd_triplane", "deform_bwd_triplane_cas", "NO_FLOAT_ATOMICS"),
    ("deform_bwd_triplane_gather", "deform_bwd_triplane_gather_texels", "TEXELS"),
    ("write_image", "write_image_rgba16f", "RGBA16F"),
    ("conv_fwd", "conv_fwd_narrow", "GEMM_NARROW"),
    ("conv_bwd", "conv_bwd_narrow", "GEMM_NARROW"),
    ("conv_bwd", "conv_bwd_direct", "CONV_DIRECT"),
    ("conv_rows", "conv_rows_narrow", "CONV_NARROW"),
    ("maxpool_bwd", "maxpool_bwd_windows", "WINDOWS"),
    ("lpips_head", "lpips_head_texels", "TEXELS"),
    ("maxpool_fwd", "maxpool_fwd_texels", "TEXELS"),
    ("conv_rows", "conv_rows_texels", "TEXELS"),
    ("conv_rows", "conv_rows_narrow_texels", "CONV_NARROW,TEXELS"),
    ("deform_bwd_reduce", "deform_bwd_reduce_tiles", "TILES"),
    ("deform_bwd_reduce", "deform_bwd_reduce_tiles_storage", "TILES,STORAGE"),
    ("deform_dense", "deform_dense_texels", "TEXELS"),
    ("deform_dense", "deform_dense_fp16", "FP16"),
    ("deform_norm", "deform_norm_texels", "TEXELS"),
    ("deform_sample", "deform_sample_texels", "TEXELS"),
    ("deform_bwd_sum", "deform_bwd_sum_texels", "TEXELS"),
    ("deform_norm_bwd", "deform_norm_bwd_texels", "TEXELS"),
];

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let root = manifest.join("../glsl");
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    println!("cargo:rerun-if-changed={}", root.display());
    println!("cargo:rerun-if-changed={}", manifest.join("build").display());

    // Shared constants: every `const uint` of glsl/common/*.glsl.
    let mut common: Vec<PathBuf> = fs::read_dir(root.join("common")).unwrap().map(|e| e.unwrap().path()).collect();
    common.sort();
    let mut shared_consts = BTreeMap::new();
    for p in &common {
        println!("cargo:rerun-if-changed={}", p.display());
        let found = consts::parse(&fs::read_to_string(p).unwrap(), &shared_consts, None);
        shared_consts.extend(found);
    }

    let compiler = shaderc::Compiler::new().expect("shaderc");
    let mut names: Vec<PathBuf> = fs::read_dir(&root).unwrap().map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "comp")).collect();
    names.sort();
    let mut builds: Vec<(PathBuf, String, Option<(&str, &str)>)> = Vec::new();
    for path in names {
        println!("cargo:rerun-if-changed={}", path.display());
        let name = path.file_stem().unwrap().to_str().unwrap().to_string();
        builds.push((path.clone(), name.clone(), None));
        for (base, variant, define) in VARIANTS {
            if *base == name {
                builds.push((path.clone(), variant.to_string(), Some((*base, *define))));
            }
        }
    }

    let mut shared = gen::Shared::default();
    let mut kernels = String::new();
    let mut layouts: BTreeMap<String, String> = BTreeMap::new();
    let mut per_kernel_consts = String::new();
    let mut table = Vec::new();
    let mut access_errors: Vec<String> = Vec::new();
    for (path, name, variant) in builds {
        let src = fs::read_to_string(&path).unwrap();
        let compile = |level: shaderc::OptimizationLevel| {
            let mut opts = shaderc::CompileOptions::new().unwrap();
            if let Some((_, d)) = variant {
                for d in d.split(',') {
                    opts.add_macro_definition(d, Some("1"));
                }
            }
            opts.set_target_env(shaderc::TargetEnv::Vulkan, shaderc::EnvVersion::Vulkan1_2 as u32);
            opts.set_optimization_level(level);
            let common = root.clone();
            opts.set_include_callback(move |file, _, _, _| {
                let p = common.join(file);
                fs::read_to_string(&p)
                    .map(|content| shaderc::ResolvedInclude { resolved_name: p.display().to_string(), content })
                    .map_err(|e| format!("{}: {e}", p.display()))
            });
            compiler
                .compile_into_spirv(&src, shaderc::ShaderKind::Compute, path.to_str().unwrap(), "main", Some(&opts))
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        };
        let shipped = compile(shaderc::OptimizationLevel::Performance);
        let named = compile(shaderc::OptimizationLevel::Zero);
        let module = reflect::parse(named.as_binary());
        access_errors.extend(check_access(&module, &reflect::written_push_members(shipped.as_binary()), &name, variant.is_some()));
        assert!(module.local_size[0] > 0, "{}: no LocalSize", path.display());
        let spv = out.join(format!("{name}.spv"));
        fs::write(&spv, shipped.as_binary_u8()).unwrap();

        let defines: Vec<&str> = variant.map(|(_, d)| d.split(',').collect()).unwrap_or_default();
        let own = consts::parse(&src, &shared_consts, Some(&defines));
        let items = (own.get("ITEMS_PER_GROUP").copied(), own.get("ITEMS_PER_GROUP_Y").copied());
        let (entry, layout) = gen::kernel(&module, &name, variant.map(|v| v.0), spv.to_str().unwrap(), items, &mut shared);
        match variant {
            Some((base, _)) => assert_eq!(layouts.get(base), Some(&layout), "{name}: its push constants differ from {base}'s"),
            None => {
                layouts.insert(name.clone(), layout);
                if !own.is_empty() {
                    writeln!(per_kernel_consts, "/// Constants `glsl/{name}.comp` declares.\npub mod {name} {{").unwrap();
                    for (k, v) in &own {
                        writeln!(per_kernel_consts, "    pub const {k}: u32 = {v};").unwrap();
                    }
                    writeln!(per_kernel_consts, "}}").unwrap();
                }
            }
        }
        kernels.push_str(&entry);
        table.push(name.to_uppercase());
    }

    assert!(access_errors.is_empty(), "buffer access declared wrong in GLSL:\n{}", access_errors.join("\n"));
    let mut gen_rs = String::from("// Generated by build.rs from glsl/*.comp: do not edit.\n");
    for text in shared.items.values() {
        gen_rs.push_str(text);
    }
    gen_rs.push_str(&kernels);
    writeln!(gen_rs, "/// Every kernel, in file order.\npub const ALL_KERNELS: &[crate::Kernel] = &[{}];", table.join(", ")).unwrap();
    fs::write(out.join("kernels_gen.rs"), gen_rs).unwrap();

    let mut consts_rs = String::from("// Generated by build.rs from the `const uint` declarations of glsl/: do not edit.\n");
    for (k, v) in &shared_consts {
        writeln!(consts_rs, "pub const {k}: u32 = {v};").unwrap();
    }
    consts_rs.push_str(&per_kernel_consts);
    fs::write(out.join("consts_gen.rs"), consts_rs).unwrap();
}

/// A push member the kernel writes must have a writable type; one it never writes must have a
/// read-only (`...In`) type, so that the declared access the host schedules by is exact. A
/// variant shares its base's push struct (checked against the base itself) and may leave one of
/// the base's outputs unwritten (the wide backward has no atomic sums): scheduled as a write,
/// that costs a barrier too many, never one too few.
fn check_access(m: &reflect::Module, written: &std::collections::HashSet<u32>, name: &str, variant: bool) -> Vec<String> {
    let mut errors = Vec::new();
    let Some(block) = m.push_block else { return errors };
    let reflect::Ty::Struct { members } = &m.types[&block] else { return errors };
    for (i, &t) in members.iter().enumerate() {
        if let reflect::Ty::BufferRef { pointee } = m.types[&t] {
            let member = m.member_names.get(&(block, i as u32)).cloned().unwrap_or_default();
            let writes = m.block_writes(pointee);
            let does = written.contains(&(i as u32));
            if does && !writes {
                errors.push(format!("{name}: {member}: written through the read-only type {}", m.name(pointee)));
            } else if !does && writes && !variant {
                errors.push(format!("{name}: {member}: never written: declare it with a read-only type instead of {}", m.name(pointee)));
            }
        }
    }
    errors
}
