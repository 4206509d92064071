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
