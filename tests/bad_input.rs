//! Bad input gives a clear error naming the problem, never a GPU fault or a panic.
mod common;
use common::gpu;
use gpu_style::backend::gpu::{GpuBackend, GpuOptions};
use gpu_style::backend::{Conv1dOps, ElementwiseOps, MatmulOps};
use gpu_style::backend::{Conv1dSpec, Padding, TensorOps, Transpose};
use gpu_style::Error;

#[test]
fn matmul_shape_mismatch_names_op_and_shapes() {
    let g = gpu();
    let a = g.zeros(&[3, 4]).unwrap();
    let b = g.zeros(&[5, 6]).unwrap();
    let e = g.matmul(&a, Transpose::No, &b, Transpose::No, None).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, Error::Shape { op: "matmul", .. }), "{msg}");
    assert!(msg.contains("[3, 4]") && msg.contains("[5, 6]"), "{msg}");
}

#[test]
fn conv1d_bad_shapes_are_errors() {
    let g = gpu();
    let x = g.zeros(&[2, 3, 10]).unwrap();
    let w = g.zeros(&[4, 5, 3]).unwrap();
    let msg = g.conv1d(&x, &w, None, Conv1dSpec::default()).unwrap_err().to_string();
    assert!(
        msg.contains("conv1d") && msg.contains("[2, 3, 10]") && msg.contains("[4, 5, 3]"),
        "{msg}"
    );
    let even = g.zeros(&[4, 3, 4]).unwrap();
    assert!(g
        .conv1d(&x, &even, None, Conv1dSpec::default())
        .unwrap_err()
        .to_string()
        .contains("even"));
    // reflect padding wider than the clip
    let wide = g.zeros(&[4, 3, 31]).unwrap();
    let msg = g.conv1d(&x, &wide, None, Conv1dSpec::new(Padding::Reflect)).unwrap_err().to_string();
    assert!(msg.contains("reflect"), "{msg}");
}

#[test]
fn elementwise_mismatch_is_an_error() {
    let g = gpu();
    let a = g.zeros(&[7]).unwrap();
    let b = g.zeros(&[8]).unwrap();
    let msg = g.add(&a, &b).unwrap_err().to_string();
    assert!(msg.contains("add_scaled") && msg.contains("[7]") && msg.contains("[8]"), "{msg}");
    assert!(g.from_slice(&[1.0, 2.0], &[3]).is_err());
}

#[test]
fn unknown_device_lists_the_adapters() {
    let e = GpuBackend::new(&GpuOptions {
        device: Some("no-such-adapter-xyz".into()),
        ..Default::default()
    })
    .err()
    .unwrap();
    let msg = e.to_string();
    assert!(
        msg.contains("no adapter matches 'no-such-adapter-xyz'") && msg.contains("0: "),
        "{msg}"
    );
    let e = GpuBackend::new(&GpuOptions { device: Some("99".into()), ..Default::default() })
        .err()
        .unwrap();
    assert!(e.to_string().contains("out of range"), "{e}");
}

#[test]
fn oversized_tensor_is_out_of_memory_error() {
    let g = gpu();
    let limit = g.limits().max_storage_buffer_binding_size as usize;
    let e = g.zeros(&[limit / 4 + 1024]).unwrap_err();
    assert!(matches!(e, Error::OutOfMemory { .. }), "{e}");
    assert!(e.to_string().contains("binding limit"), "{e}");
}

#[test]
fn a_diverged_model_is_never_saved_and_the_good_checkpoint_stays_byte_identical() {
    use gpu_style::backend::cpu::CpuBackend;
    use gpu_style::models::{ContactNet, ContactNetConfig};
    use gpu_style::nn::checkpoint::CheckpointMeta;
    use gpu_style::nn::ParamSet;
    use gpu_style::train::checkpoint;
    let be = CpuBackend::new();
    let net = ContactNet::new(&be, ContactNetConfig::tiny(), 1).unwrap();
    let dir = std::env::temp_dir().join(format!("gpu-style-nan-save-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("good.safetensors");
    let meta = CheckpointMeta {
        model: "contact_net".into(),
        config: serde_json::to_value(&net.config).unwrap(),
        input_norm: gpu_style::motion::windows::NormStats { mean: vec![0.0; 3], std: vec![1.0; 3] },
        output_norm: None,
        step: 1,
        epoch: 1,
        dataset: "test".into(),
        split: "none".into(),
        code_revision: "test".into(),
        data_credit: String::new(),
        metrics: serde_json::Value::Null,
    };
    checkpoint::save(&be, &net, None, &meta, &path).unwrap();
    let before = std::fs::read(&path).unwrap();
    let p = &net.params()[0];
    let mut w = be.to_vec(&p.value).unwrap();
    w[0] = f32::NAN;
    be.write(&p.value, &w).unwrap();
    let e = checkpoint::save(&be, &net, None, &meta, &path).unwrap_err().to_string();
    assert!(e.contains("not saving") && e.contains(&p.name), "{e}");
    assert_eq!(std::fs::read(&path).unwrap(), before, "the good checkpoint is byte-identical");
    // a file with a non-finite weight is refused by the loader, naming the tensor
    let bad = dir.join("bad.safetensors");
    gpu_style::nn::weights::save(&be, &net, &[], Default::default(), &bad).unwrap();
    let fresh = ContactNet::new(&be, ContactNetConfig::tiny(), 2).unwrap();
    let e = gpu_style::nn::weights::load(&be, &fresh, &bad).unwrap_err().to_string();
    assert!(e.contains(&p.name) && e.contains("NaN"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn hostile_headers_are_refused_before_they_allocate() {
    use gpu_style::motion::bvh::Bvh;
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/clips/synth_neutral.bvh"
    ))
    .unwrap();
    let with_time = |t: &str| {
        let mut lines: Vec<String> = text.lines().map(String::from).collect();
        let k = lines.iter().position(|l| l.starts_with("Frame Time")).unwrap();
        lines[k] = format!("Frame Time: {t}");
        lines.join("\n")
    };
    for t in ["10", "5", "0.0000001"] {
        let e = Bvh::parse("clip.bvh", &with_time(t)).unwrap_err().to_string();
        assert!(e.contains("clip.bvh") && e.contains("frame time"), "Frame Time {t}: {e}");
    }
    // a byte-order mark is skipped
    let bom = format!("\u{feff}{text}");
    assert!(Bvh::parse("bom.bvh", &bom).is_ok());
    // a huge token is cut in the message, its control bytes escaped
    let token = format!("{}\u{7}", "x".repeat(5_000_000));
    let e = Bvh::parse("big.bvh", &text.replacen("HIERARCHY", &token, 1)).unwrap_err().to_string();
    assert!(e.len() < 300 && !e.contains('\u{7}'), "{} bytes: {}", e.len(), &e[..e.len().min(200)]);
}
