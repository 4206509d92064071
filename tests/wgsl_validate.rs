//! Every kernel file parses and validates with naga (no device needed), and every file in wgsl/
//! is registered with the runtime.
use gpu_style::backend::gpu::pipelines::{shader_source, SHADERS};

#[test]
fn every_wgsl_file_validates_with_naga() {
    for (family, _) in SHADERS {
        let src = shader_source(family, None).unwrap();
        let module = naga::front::wgsl::parse_str(&src)
            .unwrap_or_else(|e| panic!("wgsl/{family}.wgsl: {}", e.emit_to_string(&src)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("wgsl/{family}.wgsl fails validation: {e:?}"));
        assert!(!module.entry_points.is_empty(), "wgsl/{family}.wgsl has no entry point");
    }
}

#[test]
fn every_wgsl_file_is_registered() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("wgsl");
    for entry in std::fs::read_dir(dir).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        let Some(family) = name.strip_suffix(".wgsl") else { continue };
        if family == "prelude" {
            continue;
        }
        assert!(
            SHADERS.iter().any(|(f, _)| *f == family),
            "wgsl/{name} is not in pipelines::SHADERS"
        );
    }
}

/// Each launcher's `#[repr(C)]` uniform has the fields of its WGSL struct, by name, in order, at
/// the same byte offsets, and the same size: a uniform filled by position can no longer put a
/// value in the wrong slot. Every uniform struct bound at binding 0 in a WGSL file is covered.
#[test]
fn every_uniform_matches_its_wgsl_struct() {
    let layouts = gpu_style::backend::gpu::uniform_layouts();
    let mut covered = std::collections::HashSet::new();
    for l in &layouts {
        let src = shader_source(l.family, None).unwrap();
        let module = naga::front::wgsl::parse_str(&src).unwrap();
        let found = module.types.iter().find_map(|(_, ty)| match &ty.inner {
            naga::TypeInner::Struct { members, span }
                if ty.name.as_deref() == Some(l.wgsl_struct) =>
            {
                Some((members.clone(), *span))
            }
            _ => None,
        });
        let (members, span) = found.unwrap_or_else(|| {
            panic!("wgsl/{}.wgsl has no struct {} ({})", l.family, l.wgsl_struct, l.rust)
        });
        let wgsl: Vec<(String, usize)> = members
            .iter()
            .map(|m| (m.name.clone().unwrap_or_default(), m.offset as usize))
            .collect();
        let rust: Vec<(String, usize)> =
            l.fields.iter().map(|(n, o)| (n.to_string(), *o)).collect();
        assert_eq!(rust, wgsl, "{} against wgsl/{}.wgsl's {}", l.rust, l.family, l.wgsl_struct);
        assert_eq!(
            l.size, span as usize,
            "{}: size against wgsl/{}.wgsl's {}",
            l.rust, l.family, l.wgsl_struct
        );
        covered.insert((l.family, l.wgsl_struct));
    }
    // every uniform variable of every file has a Rust mirror
    for (family, _) in SHADERS {
        let src = shader_source(family, None).unwrap();
        let module = naga::front::wgsl::parse_str(&src).unwrap();
        for (_, var) in module.global_variables.iter() {
            if var.space == naga::AddressSpace::Uniform {
                let name = module.types[var.ty].name.clone().unwrap_or_default();
                assert!(
                    covered.iter().any(|(f, s)| f == family && *s == name),
                    "wgsl/{family}.wgsl's uniform {name} has no Rust struct in backend/gpu/ops"
                );
            }
        }
    }
}
