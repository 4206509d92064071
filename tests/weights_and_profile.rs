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
    assert!(
        msg.contains("first.weight") && msg.contains("[8, 3, 5]") && msg.contains("[5, 3, 5]"),
        "{msg}"
    );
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

#[test]
fn checkpoints_of_one_model_average_weight_by_weight() {
    use gpu_style::motion::windows::NormStats;
    use gpu_style::nn::checkpoint::CheckpointMeta;
    use gpu_style::train::checkpoint;
    let be = cpu();
    let dir = std::env::temp_dir().join(format!("gpu-style-average-{}", std::process::id()));
    let meta = |step: u64, config: serde_json::Value| CheckpointMeta {
        model: "contact_net".into(),
        config,
        input_norm: NormStats { mean: vec![0.0; 3], std: vec![1.0; 3] },
        output_norm: None,
        step,
        epoch: 0,
        dataset: "test".into(),
        split: "none".into(),
        code_revision: "test".into(),
        data_credit: String::new(),
        metrics: serde_json::Value::Null,
    };
    let config = serde_json::json!({"hidden": 8, "weights": {"style": null}});
    let nets: Vec<_> =
        [1, 2, 3].map(|seed| ContactNet::new(&be, ContactNetConfig::tiny(), seed).unwrap()).into();
    let paths: Vec<_> = (0..3).map(|i| dir.join(format!("c{i}.safetensors"))).collect();
    for (i, (net, p)) in nets.iter().zip(&paths).enumerate() {
        // loss weights may differ between fine-tunes of one model
        let mut c = config.clone();
        c["weights"]["style"] = serde_json::json!(i as f32 * 0.1);
        checkpoint::save(&be, net, None, &meta(100 + 10 * i as u64, c), p).unwrap();
    }
    let out = dir.join("average.safetensors");
    let m = checkpoint::average(&paths, &out).unwrap();
    assert_eq!(m.step, 120, "the latest checkpoint's metadata");
    assert_eq!(m.metrics["averaged_from"].as_array().map(|a| a.len()), Some(3));
    let avg = ContactNet::new(&be, ContactNetConfig::tiny(), 9).unwrap();
    checkpoint::load(&be, &avg, None, &out).unwrap();
    for (k, p) in avg.params().iter().enumerate() {
        let got = be.to_vec(&p.value).unwrap();
        let want: Vec<f32> = (0..got.len())
            .map(|i| {
                nets.iter().map(|n| be.to_vec(&n.params()[k].value).unwrap()[i]).sum::<f32>() / 3.0
            })
            .collect();
        common::assert_close(&p.name, &got, &want, 1e-6, 1e-7);
    }
    // another model (another config, or other tensors) is refused, naming both files
    checkpoint::save(
        &be,
        &nets[0],
        None,
        &meta(5, serde_json::json!({"hidden": 9})),
        &dir.join("other.safetensors"),
    )
    .unwrap();
    let e = checkpoint::average(&[paths[0].clone(), dir.join("other.safetensors")], &out)
        .unwrap_err()
        .to_string();
    assert!(e.contains("different model configs") && e.contains("other.safetensors"), "{e}");
    let mut small = ContactNetConfig::tiny();
    small.hidden = 5;
    checkpoint::save(
        &be,
        &ContactNet::new(&be, small, 1).unwrap(),
        None,
        &meta(5, config.clone()),
        &dir.join("small.safetensors"),
    )
    .unwrap();
    let e = checkpoint::average(&[paths[0].clone(), dir.join("small.safetensors")], &out)
        .unwrap_err()
        .to_string();
    assert!(e.contains("different tensors") && e.contains("small.safetensors"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// f16 files: written rounded to half precision and read back as f32; a value past f16's range
/// is refused by name rather than stored as infinity.
#[test]
fn f16_weights_round_trip_and_refuse_what_does_not_fit() {
    use gpu_style::nn::weights::{read_all, save_host_as, HostTensor, StoredDtype};
    let dir = std::env::temp_dir().join(format!("gpu-style-f16w-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("w.safetensors");
    let data = vec![0.1f32, -2.5, 1e-3, 60000.0];
    let t = HostTensor { name: "w".into(), shape: vec![4], data: data.clone() };
    save_host_as([&t], Default::default(), &path, StoredDtype::F16).unwrap();
    let back = read_all(&std::fs::read(&path).unwrap(), &path).unwrap();
    for (a, b) in back[0].data.iter().zip(&data) {
        assert_eq!(*a, half::f16::from_f32(*b).to_f32());
        assert!((a - b).abs() <= 1e-3 * b.abs().max(1.0), "{a} vs {b}");
    }
    assert!(std::fs::metadata(&path).unwrap().len() < 200, "two bytes a value");
    let big = HostTensor { name: "big".into(), shape: vec![1], data: vec![1e6] };
    let err =
        save_host_as([&big], Default::default(), &dir.join("big.safetensors"), StoredDtype::F16)
            .unwrap_err()
            .to_string();
    assert!(err.contains("big") && err.contains("65504"), "{err}");
    assert!(!dir.join("big.safetensors").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_buffer_pool_reports_its_peak_device_memory() {
    // a backend of its own: the shared one's pool is used by the other tests at the same time
    let be = GpuBackend::new(&GpuOptions::default()).unwrap();
    be.reset_pool_peak();
    let base = be.pool_stats().bytes_peak;
    let mib = 1 << 20;
    {
        let a = be.from_slice(&vec![1.0f32; mib / 4], &[mib / 4]).unwrap();
        let b = be.from_slice(&vec![2.0f32; mib / 2], &[mib / 2]).unwrap();
        let held = be.pool_stats();
        assert!(held.bytes_live >= 3 * mib as u64, "live {} bytes", held.bytes_live);
        drop((a, b));
    }
    let after = be.pool_stats();
    assert_eq!(after.bytes_live, 0, "every tensor went back to the pool");
    assert!(
        after.bytes_peak >= base + 3 * mib as u64,
        "peak {} bytes for 3 MiB of tensors",
        after.bytes_peak
    );
    // a new peak starts from what the pool holds once its idle buffers are freed
    be.reset_pool_peak();
    assert_eq!(be.pool_stats().bytes_peak, 0);
}
