//! The `gpu-style` binary as a user runs it: the main job from a folder other than the project
//! root, and bad input that must end in a named error with a failing exit status, not a panic.
//! The CPU reference runs the (small) synthetic models, so these need no Vulkan driver (the
//! first-run notice test needs one and says so where there is none).
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use gpu_style::motion::clip::Clip;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gpu-style-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs the binary in `cwd` with `args`.
fn gpu_style(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gpu-style")).current_dir(cwd).args(args).output().expect("the gpu-style binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn the_main_job_runs_from_another_folder() {
    // the shipped models and example clips are named relative to the project root; started
    // elsewhere, the binary must still find them (gpu_style::shipped)
    let dir = scratch("main-job");
    let out = dir.join("out.bvh");
    let o = gpu_style(&dir, &["transfer", "--cpu", "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "the main job failed from {}: {}", dir.display(), stderr(&o));
    let example = Clip::read(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/clips/synth_neutral.bvh"), None).unwrap();
    let written = Clip::read(&out, None).unwrap();
    assert_eq!(written.skeleton.names, example.skeleton.names, "the output is on the content's skeleton");
    assert_eq!(written.frames(), example.frames());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_folder_of_content_clips_is_transferred_clip_by_clip() {
    // every .bvh of the folder into the output folder under its own name; a bad clip is named
    // and skipped, and the call fails at the end
    let dir = scratch("folder");
    let clips = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/clips");
    std::fs::create_dir_all(dir.join("in")).unwrap();
    for name in ["synth_neutral.bvh", "synth_old.bvh"] {
        std::fs::copy(clips.join(name), dir.join("in").join(name)).unwrap();
    }
    std::fs::write(dir.join("in/notes.txt"), "not a clip").unwrap();
    let o = gpu_style(&dir, &["transfer", "--cpu", "--content", "in", "-o", "out"]);
    assert!(o.status.success(), "{}", stderr(&o));
    for name in ["synth_neutral.bvh", "synth_old.bvh"] {
        let input = Clip::read(&dir.join("in").join(name), None).unwrap();
        let output = Clip::read(&dir.join("out").join(name), None).unwrap();
        assert_eq!((output.frames(), &output.skeleton.names), (input.frames(), &input.skeleton.names), "{name}");
    }
    assert_eq!(std::fs::read_dir(dir.join("out")).unwrap().count(), 2, "only the .bvh files are transferred");

    let text = std::fs::read_to_string(clips.join("synth_limping.bvh")).unwrap();
    std::fs::write(dir.join("in/cut.bvh"), &text[..text.len() / 3]).unwrap();
    let o = gpu_style(&dir, &["transfer", "--cpu", "--content", "in", "-o", "out2"]);
    let err = stderr(&o);
    assert!(!o.status.success() && err.contains("1 of 3 clips failed") && err.contains("cut.bvh") && !err.contains("panicked"), "{err}");
    assert!(dir.join("out2/synth_old.bvh").is_file(), "the good clips are still written");

    for (args, named) in [
        (&["transfer", "--cpu", "--content", "in", "-o", "in"][..], "is the content folder"),
        (&["transfer", "--cpu", "--content", "in", "-o", "x.bvh"][..], "names the folder"),
    ] {
        let o = gpu_style(&dir, args);
        assert!(!o.status.success() && stderr(&o).contains(named), "{args:?}: {}", stderr(&o));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_ends_in_a_named_error() {
    let dir = scratch("bad-input");
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/clips/synth_neutral.bvh");
    let text = std::fs::read_to_string(&example).unwrap();
    // a clip cut to 10 frames, shorter than the generator's 64-frame window: it is looped
    let lines: Vec<&str> = text.lines().collect();
    let at = lines.iter().position(|l| l.starts_with("Frame Time")).unwrap();
    let short: Vec<String> = lines[..at - 1].iter().map(|l| l.to_string()).chain(["Frames: 10".to_string(), lines[at].to_string()]).chain(lines[at + 1..at + 11].iter().map(|l| l.to_string())).collect();
    std::fs::write(dir.join("short.bvh"), short.join("\n") + "\n").unwrap();
    std::fs::write(dir.join("cut.bvh"), &text[..text.len() / 3]).unwrap();
    let o = gpu_style(&dir, &["transfer", "--cpu", "--content", "short.bvh", "-o", "short_out.bvh"]);
    assert!(o.status.success(), "a 10-frame content: {}", stderr(&o));
    assert_eq!(Clip::read(&dir.join("short_out.bvh"), None).unwrap().frames(), 10, "the output keeps the content's 10 frames");
    let cases: [(&[&str], &str); 4] = [
        (&["transfer", "--cpu", "-o", "no-such-folder/out.bvh"], "the folder no-such-folder does not exist"),
        (&["transfer", "--cpu", "--content", "missing.bvh"], "missing.bvh"),
        (&["transfer", "--cpu", "--content", "cut.bvh"], "cut.bvh"),
        (&["transfer", "--cpu", "--style-weight", "1.5"], "[0, 1]"),
    ];
    for (args, named) in cases {
        let o = gpu_style(&dir, args);
        let err = stderr(&o);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert!(err.contains(named), "{args:?}: the error does not name {named:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn retarget_writes_the_input_frame_rate() {
    // a 60 fps walk onto the example skeleton comes back at 60 fps, not the pipeline's 30, with
    // the input's frame count
    let dir = scratch("retarget");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let walk = Clip::read(&root.join("assets/clips/synth_neutral.bvh"), None).unwrap().resample(60.0);
    let input = dir.join("walk60.bvh");
    walk.to_bvh().write(&input).unwrap();
    let out = dir.join("out.bvh");
    let onto = root.join("assets/clips/synth_proud.bvh");
    let o = gpu_style(&dir, &["retarget", input.to_str().unwrap(), "--onto", onto.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "retarget failed: {}", stderr(&o));
    let written = Clip::read(&out, None).unwrap();
    assert!((written.fps - 60.0).abs() < 1e-6, "written at {} fps", written.fps);
    assert_eq!(written.frames(), walk.frames());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_first_run_with_a_driver_says_it_is_compiling_once() {
    // A first run compiles every kernel it uses (tens of seconds on lavapipe), so it says so,
    // and a marker in the cache folder keeps the next run quiet.
    let dir = scratch("first-run");
    let run = || Command::new(env!("CARGO_BIN_EXE_gpu-style")).arg("first-dispatch").env("GPU_STYLE_CACHE_DIR", &dir).output().expect("the gpu-style binary runs");
    let first = run();
    if !first.status.success() {
        eprintln!("NOTE: no Vulkan adapter here ({}); skipped", stderr(&first).lines().last().unwrap_or(""));
        return;
    }
    let notice = "first run of these kernels with this driver";
    assert!(stderr(&first).contains(notice), "the first run does not say it compiles: {}", stderr(&first));
    let second = run();
    assert!(second.status.success(), "{}", stderr(&second));
    assert!(!stderr(&second).contains(notice), "the second run repeats the notice: {}", stderr(&second));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_training_settings_are_refused_before_any_work() {
    let dir = scratch("bad-settings");
    for (args, says) in [
        (vec!["train", "contact", "--cpu", "--lr", "nan"], "--lr NaN"),
        (vec!["train", "contact", "--cpu", "--lr", "0"], "--lr 0"),
        (vec!["train", "contact", "--cpu", "--lr=-1"], "--lr -1"),
        (vec!["train", "contact", "--cpu", "--batch", "0"], "'0' for '--batch <BATCH>': must be at least 1"),
        (vec!["train", "contact", "--cpu", "--epochs", "0"], "'0' for '--epochs <EPOCHS>': must be at least 1"),
        (vec!["train", "manifold", "--cpu", "--batch", "0"], "'0' for '--batch <BATCH>': must be at least 1"),
        (vec!["synth", "--frames", "0", "-o", "x.bvh"], "must be at least 1"),
        (vec!["synth", "--turn", "nan", "-o", "x.bvh"], "--turn NaN"),
    ] {
        let o = gpu_style(&dir, &args);
        let err = stderr(&o);
        assert!(!o.status.success(), "{args:?} exited 0");
        assert!(err.contains(says) && !err.contains("panicked"), "{args:?}: {err}");
    }
    assert!(std::fs::read_dir(&dir).unwrap().next().is_none(), "nothing was written");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn outputs_never_replace_inputs_links_or_devices() {
    let dir = scratch("outputs");
    let content = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/clips/synth_neutral.bvh");
    let copy = dir.join("content.bvh");
    std::fs::copy(&content, &copy).unwrap();
    let before = std::fs::read(&copy).unwrap();
    let o = gpu_style(&dir, &["transfer", "--cpu", "--content", "content.bvh", "-o", "content.bvh"]);
    assert!(!o.status.success() && stderr(&o).contains("overwrite the input"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&copy).unwrap(), before, "the input is untouched");
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(dir.join("elsewhere.bvh"), dir.join("link.bvh")).unwrap();
        let o = gpu_style(&dir, &["transfer", "--cpu", "--content", "content.bvh", "-o", "link.bvh"]);
        assert!(!o.status.success() && stderr(&o).contains("symbolic link"), "{}", stderr(&o));
        let o = gpu_style(&dir, &["transfer", "--cpu", "--content", "content.bvh", "-o", "/dev/null"]);
        assert!(!o.status.success() && stderr(&o).contains("not a regular file"), "{}", stderr(&o));
    }
    // a write that fails leaves no temporary file behind
    let target = dir.join("a_folder");
    std::fs::create_dir(&target).unwrap();
    assert!(gpu_style::fsio::write_atomic(&target, b"x").is_err());
    let names: Vec<String> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "stray temporary files: {names:?}");
    // two writers of one path: every write completes whole, and one of them is what is left
    let shared = dir.join("shared.txt");
    let writers: Vec<_> = (0..8u8).map(|k| { let p = shared.clone(); std::thread::spawn(move || gpu_style::fsio::write_atomic(&p, &vec![b'a' + k; 100_000])) }).collect();
    for w in writers {
        w.join().unwrap().unwrap();
    }
    let left = std::fs::read(&shared).unwrap();
    assert!(left.len() == 100_000 && left.iter().all(|&b| b == left[0]), "the file is one writer's whole output");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn transfer_writes_the_content_frame_rate_and_length() {
    let dir = scratch("transfer-fps");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let walk = Clip::read(&root.join("assets/clips/synth_neutral.bvh"), None).unwrap().resample(60.0);
    walk.to_bvh().write(&dir.join("walk60.bvh")).unwrap();
    let o = gpu_style(&dir, &["transfer", "--cpu", "--content", "walk60.bvh", "-o", "out.bvh"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = Clip::read(&dir.join("out.bvh"), None).unwrap();
    assert!((out.fps - 60.0).abs() < 1e-6, "written at {} fps", out.fps);
    assert_eq!(out.frames(), walk.frames());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn reconstruct_writes_on_the_input_rig() {
    // a clip on the synthetic skeleton through the Bandai manifold (retargeted from the shipped
    // generator's reference pose and back) comes back on its own skeleton, rate and length
    let dir = scratch("reconstruct");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let walk = Clip::read(&root.join("assets/clips/synth_neutral.bvh"), None).unwrap().resample(60.0);
    let input = dir.join("walk60.bvh");
    walk.to_bvh().write(&input).unwrap();
    let out = dir.join("out.bvh");
    let o = gpu_style(&dir, &["reconstruct", input.to_str().unwrap(), out.to_str().unwrap()]);
    assert!(o.status.success(), "reconstruct failed: {}", stderr(&o));
    let written = Clip::read(&out, None).unwrap();
    assert_eq!(written.skeleton.names, walk.skeleton.names);
    assert!((written.fps - 60.0).abs() < 1e-6, "written at {} fps", written.fps);
    assert_eq!(written.frames(), walk.frames());
    // the reconstruction walks where the input does
    let hips = walk.skeleton.role(gpu_style::motion::skeleton::Role::Hips);
    let (a, b) = (walk.poses(), written.poses());
    let gap = a.iter().zip(&b).map(|(p, q)| (p.positions[hips] - q.positions[hips]).length()).sum::<f64>() / a.len() as f64;
    assert!(gap < 10.0, "the reconstruction's hips are {gap} cm from the input's on average");
    let _ = std::fs::remove_dir_all(&dir);
}
