//! Weight files round-trip and fail clearly; the profiler attributes GPU time to kernels.
mod common;
use common::{cpu, gpu, random};
use gpu_style::backend::gpu::{GpuBackend, GpuOptions};
use gpu_style::backend::prelude::*;
use gpu_style::backend::Transpose;
use gpu_style::models::{ContactNet, ContactNetConfig};
use gpu_style::nn::weights;
use gpu_style::nn::ParamSet;
use std::collections::HashMap;

#[test]
fn safetensors_round_trip_between_backends() {
    let dir = std::env::temp_dir().join(format!("gpu-style-weights-{}", std::process::id()));
    let path = dir.join("net.safetensors");
    let saved = ContactNet::new(gpu(), ContactNetConfig::tiny(), 21).unwrap();
    weights::save(gpu(), &saved, &[], HashMap::from([("k".into(), "v".into())]), &path).unwrap();
    // load into a differently initialised model on the other backend
    let loaded = ContactNet::new(&cpu(), ContactNetConfig::tiny(), 99).unwrap();
    weights::load(&cpu(), &loaded, &path).unwrap();
    for (a, b) in saved.params().iter().zip(loaded.params()) {
        assert_eq!(a.name, b.name);
        assert_eq!(gpu().to_vec(&a.value).unwrap(), cpu().to_vec(&b.value).unwrap(), "{}", a.name);
    }
    // a model of another shape is refused with the param's name and both shapes
    let mut other = ContactNetConfig::tiny();
    other.hidden = 5;
    let wrong = ContactNet::new(&cpu(), other, 1).unwrap();
    let msg = weights::load(&cpu(), &wrong, &path).unwrap_err().to_string();
    assert!(msg.contains("first.weight") && msg.contains("[8, 3, 5]") && msg.contains("[5, 3, 5]"), "{msg}");
    let missing = dir.join("missing.safetensors");
    let msg = weights::load(&cpu(), &wrong, &missing).unwrap_err().to_string();
    assert!(msg.contains("missing.safetensors"), "{msg}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn profiler_reports_each_kernel() {
    let g = GpuBackend::new(&GpuOptions::default()).unwrap();
    if g.enable_profiling().is_err() {
        panic!("{} has no timestamp queries inside passes", g.device_name());
    }
    let a = g.from_slice(&random(1, 64 * 64, -1.0, 1.0), &[64, 64]).unwrap();
    let c = g.matmul(&a, Transpose::No, &a, Transpose::No, None).unwrap();
    let d = g.add(&c, &c).unwrap();
    g.to_vec(&d).unwrap();
    let report = g.profile_report();
    let names: Vec<&str> = report.iter().map(|k| k.kernel.as_str()).collect();
    assert!(names.iter().any(|n| n.starts_with("matmul")), "{names:?}");
    assert!(names.iter().any(|n| n.starts_with("elementwise::add_scaled")), "{names:?}");
    assert!(report.iter().all(|k| k.dispatches >= 1 && k.total_ms >= 0.0));
}
