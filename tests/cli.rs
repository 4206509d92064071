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
    Command::new(env!("CARGO_BIN_EXE_gpu-style"))
        .current_dir(cwd)
        .args(args)
        .output()
        .expect("the gpu-style binary runs")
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
    let example = Clip::read(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/clips/synth_neutral.bvh"),
        None,
    )
    .unwrap();
    let written = Clip::read(&out, None).unwrap();
    assert_eq!(
        written.skeleton.names, example.skeleton.names,
        "the output is on the content's skeleton"
    );
    assert_eq!(written.frames(), example.frames());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_folder_of_content_clips_is_transferred_clip_by_clip() {
    // every .bvh of the folder into the output folder as <name>__<style>.bvh; a bad clip is
    // named and skipped, and the call fails at the end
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
        let output =
            Clip::read(&dir.join("out").join(name.replace(".bvh", "__synth_proud.bvh")), None)
                .unwrap();
        assert_eq!(
            (output.frames(), &output.skeleton.names),
            (input.frames(), &input.skeleton.names),
            "{name}"
        );
    }
    let written = std::fs::read_dir(dir.join("out"))
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "bvh"))
        .count();
    assert_eq!(written, 2, "only the .bvh files are transferred");

    let text = std::fs::read_to_string(clips.join("synth_limping.bvh")).unwrap();
    std::fs::write(dir.join("in/cut.bvh"), &text[..text.len() / 3]).unwrap();
    let o = gpu_style(&dir, &["transfer", "--cpu", "--content", "in", "-o", "out2"]);
    let err = stderr(&o);
    assert!(
        !o.status.success()
            && err.contains("1 of 3 pairs failed")
            && err.contains("cut.bvh")
            && !err.contains("panicked"),
        "{err}"
    );
    assert!(
        dir.join("out2/synth_old__synth_proud.bvh").is_file(),
        "the good clips are still written"
    );

    for (args, named) in [
        (
            &["transfer", "--cpu", "--content", "in", "-o", "in", "--name", "{content}"][..],
            "is the content folder",
        ),
        (&["transfer", "--cpu", "--content", "in", "-o", "x.bvh"][..], "names the folder"),
        (
            &[
                "transfer",
                "--cpu",
                "--content",
                "in",
                "--style",
                "in",
                "--name",
                "{content}",
                "-o",
                "o3",
            ][..],
            "needs {style}",
        ),
        (&["transfer", "--cpu", "--content", "in", "--shard", "2/2", "-o", "o4"][..], "0 ≤ i < n"),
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
    let short: Vec<String> = lines[..at - 1]
        .iter()
        .map(|l| l.to_string())
        .chain(["Frames: 10".to_string(), lines[at].to_string()])
        .chain(lines[at + 1..at + 11].iter().map(|l| l.to_string()))
        .collect();
    std::fs::write(dir.join("short.bvh"), short.join("\n") + "\n").unwrap();
    std::fs::write(dir.join("cut.bvh"), &text[..text.len() / 3]).unwrap();
    let o =
        gpu_style(&dir, &["transfer", "--cpu", "--content", "short.bvh", "-o", "short_out.bvh"]);
    assert!(o.status.success(), "a 10-frame content: {}", stderr(&o));
    assert_eq!(
        Clip::read(&dir.join("short_out.bvh"), None).unwrap().frames(),
        10,
        "the output keeps the content's 10 frames"
    );
    let cases: [(&[&str], &str); 7] = [
        (
            &["transfer", "--cpu", "-o", "no-such-folder/out.bvh"],
            "the folder no-such-folder does not exist",
        ),
        (&["transfer", "--cpu", "--content", "missing.bvh"], "missing.bvh"),
        (&["transfer", "--cpu", "--content", "cut.bvh"], "cut.bvh"),
        (&["transfer", "--cpu", "--style-weight", "1.5"], "[0, 1]"),
        (&["transfer", "--cpu", "--refine-hold", "-1"], "--refine-hold -1"),
        (&["transfer", "--cpu", "--refine-lift", "-0.5"], "--refine-lift -0.5"),
        (&["transfer", "--cpu", "--refine-steps", "-3"], "--refine-steps"),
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
    let walk =
        Clip::read(&root.join("assets/clips/synth_neutral.bvh"), None).unwrap().resample(60.0);
    let input = dir.join("walk60.bvh");
    walk.to_bvh().write(&input).unwrap();
    let out = dir.join("out.bvh");
    let onto = root.join("assets/clips/synth_proud.bvh");
    let o = gpu_style(
        &dir,
        &[
            "retarget",
            input.to_str().unwrap(),
            "--onto",
            onto.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ],
    );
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
    let run = || {
        Command::new(env!("CARGO_BIN_EXE_gpu-style"))
            .arg("first-dispatch")
            .env("GPU_STYLE_CACHE_DIR", &dir)
            .output()
            .expect("the gpu-style binary runs")
    };
    let first = run();
    if !first.status.success() {
        eprintln!(
            "NOTE: no Vulkan adapter here ({}); skipped",
            stderr(&first).lines().last().unwrap_or("")
        );
        return;
    }
    let notice = "first run of these kernels with this driver";
    assert!(
        stderr(&first).contains(notice),
        "the first run does not say it compiles: {}",
        stderr(&first)
    );
    let second = run();
    assert!(second.status.success(), "{}", stderr(&second));
    assert!(
        !stderr(&second).contains(notice),
        "the second run repeats the notice: {}",
        stderr(&second)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `analyze output`, the source of the README's transfer figures, on a clip against itself:
/// it follows itself exactly, and Fv's planted and in-the-air parts add up to it.
#[test]
fn analyze_output_of_a_clip_against_itself_follows_it_exactly() {
    let dir = scratch("analyze-self");
    let clip = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/clips/synth_neutral.bvh");
    let clip = clip.to_str().unwrap();
    let o = gpu_style(&dir, &["analyze", "output", clip, "--content", clip, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let d: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let (out, content) = (&d["clips"]["output"], &d["clips"]["content"]);
    assert_eq!(out, content, "the same clip measures the same");
    let fv = out["fv"].as_f64().unwrap();
    let parts = out["fv_planted"].as_f64().unwrap() + out["fv_in_air"].as_f64().unwrap();
    assert!(fv > 0.0 && (parts - fv).abs() < 1e-9, "Fv {fv}, its parts {parts}");
    for source in ["content", "trajectory"] {
        let f = &d["output_against"][source];
        for key in ["hips_xz_error_cm", "facing_error_deg", "hips_height_difference_cm"] {
            assert_eq!(f[key].as_f64(), Some(0.0), "{source}: {key}");
        }
        assert_eq!(f["stance_difference"], serde_json::json!([0.0, 0.0]), "{source}");
        let c = &f["contact_changes"];
        assert!(c["matched"].as_u64().unwrap() > 0, "{source}: the walk changes contact");
        assert!(c["matched"] == c["predicted"] && c["matched"] == c["truth"], "{source}: {c}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_training_settings_are_refused_before_any_work() {
    let dir = scratch("bad-settings");
    for (args, says) in [
        (vec!["train", "contact", "--cpu", "--lr", "nan"], "--lr NaN"),
        (vec!["train", "contact", "--cpu", "--lr", "0"], "--lr 0"),
        (vec!["train", "contact", "--cpu", "--lr=-1"], "--lr -1"),
        (
            vec!["train", "contact", "--cpu", "--batch", "0"],
            "'0' for '--batch <BATCH>': must be at least 1",
        ),
        (
            vec!["train", "contact", "--cpu", "--epochs", "0"],
            "'0' for '--epochs <EPOCHS>': must be at least 1",
        ),
        (
            vec!["train", "manifold", "--cpu", "--batch", "0"],
            "'0' for '--batch <BATCH>': must be at least 1",
        ),
        (
            vec!["train", "transfer", "--cpu", "--contact-loss=-1"],
            "must be finite and not negative",
        ),
        (
            vec!["train", "transfer", "--cpu", "--style-loss", "nan"],
            "must be finite and not negative",
        ),
        (
            vec!["train", "transfer", "--cpu", "--foot-lift-loss", "0.1"],
            "give --foot-planting-loss too",
        ),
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
    let o =
        gpu_style(&dir, &["transfer", "--cpu", "--content", "content.bvh", "-o", "content.bvh"]);
    assert!(!o.status.success() && stderr(&o).contains("overwrite the input"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&copy).unwrap(), before, "the input is untouched");
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(dir.join("elsewhere.bvh"), dir.join("link.bvh")).unwrap();
        let o =
            gpu_style(&dir, &["transfer", "--cpu", "--content", "content.bvh", "-o", "link.bvh"]);
        assert!(!o.status.success() && stderr(&o).contains("symbolic link"), "{}", stderr(&o));
        let o =
            gpu_style(&dir, &["transfer", "--cpu", "--content", "content.bvh", "-o", "/dev/null"]);
        assert!(!o.status.success() && stderr(&o).contains("not a regular file"), "{}", stderr(&o));
    }
    // a write that fails leaves no temporary file behind
    let target = dir.join("a_folder");
    std::fs::create_dir(&target).unwrap();
    assert!(gpu_style::fsio::write_atomic(&target, b"x").is_err());
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "stray temporary files: {names:?}");
    // two writers of one path: every write completes whole, and one of them is what is left
    let shared = dir.join("shared.txt");
    let writers: Vec<_> = (0..8u8)
        .map(|k| {
            let p = shared.clone();
            std::thread::spawn(move || gpu_style::fsio::write_atomic(&p, &vec![b'a' + k; 100_000]))
        })
        .collect();
    for w in writers {
        w.join().unwrap().unwrap();
    }
    let left = std::fs::read(&shared).unwrap();
    assert!(
        left.len() == 100_000 && left.iter().all(|&b| b == left[0]),
        "the file is one writer's whole output"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn transfer_writes_the_content_frame_rate_and_length() {
    let dir = scratch("transfer-fps");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let walk =
        Clip::read(&root.join("assets/clips/synth_neutral.bvh"), None).unwrap().resample(60.0);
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
    let walk =
        Clip::read(&root.join("assets/clips/synth_neutral.bvh"), None).unwrap().resample(60.0);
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
    let gap = a
        .iter()
        .zip(&b)
        .map(|(p, q)| (p.positions[hips] - q.positions[hips]).length())
        .sum::<f64>()
        / a.len() as f64;
    assert!(gap < 10.0, "the reconstruction's hips are {gap} cm from the input's on average");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn reconstruct_takes_clips_shorter_than_the_manifold_window() {
    // 10 frames and 1 frame, against the synthetic manifold's 64-frame window: looped to fill
    // one, the reconstruction cut back to the clip's length
    let dir = scratch("reconstruct_short");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let walk = Clip::read(&root.join("assets/clips/synth_neutral.bvh"), None).unwrap();
    for frames in [10, 1] {
        let mut short = walk.clone();
        short.rotations.truncate(frames);
        short.translations.truncate(frames);
        let input = dir.join(format!("short{frames}.bvh"));
        short.to_bvh().write(&input).unwrap();
        let out = dir.join(format!("out{frames}.bvh"));
        let o = gpu_style(
            &dir,
            &[
                "reconstruct",
                input.to_str().unwrap(),
                out.to_str().unwrap(),
                "--model",
                root.join("models/manifold_synth.safetensors").to_str().unwrap(),
            ],
        );
        assert!(o.status.success(), "reconstruct of {frames} frames failed: {}", stderr(&o));
        let written = Clip::read(&out, None).unwrap();
        assert_eq!(written.frames(), frames);
        let hips = walk.skeleton.role(gpu_style::motion::skeleton::Role::Hips);
        let gap = (short.poses()[0].positions[hips] - written.poses()[0].positions[hips]).length();
        assert!(gap < 10.0, "{frames} frames: the first frame's hips are {gap} cm off the input's");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The shipped example clips copied into `dir/name` under the given file names.
fn library(dir: &Path, name: &str, files: &[(&str, &str)]) -> PathBuf {
    let clips = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/clips");
    let at = dir.join(name);
    for (from, to) in files {
        let target = at.join(to);
        std::fs::create_dir_all(target.parent().unwrap()).unwrap();
        std::fs::copy(clips.join(from), target).unwrap();
    }
    at
}

fn manifest_lines(path: &Path) -> Vec<gpu_style::batch::ManifestLine> {
    gpu_style::batch::read_manifest(path).unwrap()
}

#[test]
fn library_shards_are_disjoint_cover_every_pair_and_stay_put() {
    use gpu_style::batch::{pairs, Input, Shard};
    let input = |k: &str| Input { path: PathBuf::from(format!("{k}.bvh")), key: k.to_string() };
    let contents: Vec<Input> = (0..6).map(|i| input(&format!("take {i} ü"))).collect();
    let styles = vec![input("proud"), input("old")];
    let out = Path::new("out");
    let all: Vec<String> = pairs(&contents, &styles, "{content}__{style}", out, Shard::ALL)
        .unwrap()
        .iter()
        .map(|p| p.output.display().to_string())
        .collect();
    assert_eq!(all.len(), 12);
    let mut seen = std::collections::HashSet::new();
    for i in 0..2 {
        for p in pairs(&contents, &styles, "{content}__{style}", out, Shard { index: i, count: 2 })
            .unwrap()
        {
            assert!(
                seen.insert(p.output.display().to_string()),
                "{} is in two shards",
                p.output.display()
            );
        }
    }
    assert_eq!(seen.len(), 12, "the shards together cover every pair");
    // a clip added to the library moves no existing pair to another shard
    let mut more = contents.clone();
    more.push(input("new take"));
    for n in [2, 3, 5] {
        let of = |cs: &[Input]| -> Vec<(String, u64)> {
            (0..n)
                .flat_map(|i| {
                    pairs(cs, &styles, "{content}__{style}", out, Shard { index: i, count: n })
                        .unwrap()
                        .into_iter()
                        .map(move |p| (p.output.display().to_string(), i))
                })
                .collect()
        };
        let (before, after) = (of(&contents), of(&more));
        for b in &before {
            assert!(after.contains(b), "{b:?} moved when a clip was added ({n} shards)");
        }
    }
    assert!(
        Shard::parse("3/2").is_err() && Shard::parse("x").is_err() && Shard::parse("0/0").is_err()
    );
    assert_eq!(Shard::parse("1/4").unwrap(), Shard { index: 1, count: 4 });
    assert!(
        pairs(&contents, &styles, "{content}", out, Shard::ALL).is_err(),
        "two styles onto one name"
    );
}

#[test]
fn a_library_run_in_shards_resumes_records_every_pair_and_survives_a_bad_clip() {
    let dir = scratch("library");
    library(
        &dir,
        "takes",
        &[
            ("synth_neutral.bvh", "neutral walk.bvh"),
            ("synth_old.bvh", "sub/vieux pas é.bvh"),
            ("synth_bouncy.bvh", "bouncy.bvh"),
        ],
    );
    library(
        &dir,
        "styles",
        &[("synth_proud.bvh", "proud.bvh"), ("synth_limping.bvh", "limping.bvh")],
    );
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/clips/synth_crouched.bvh"),
    )
    .unwrap();
    std::fs::write(dir.join("takes/cut.bvh"), &text[..text.len() / 3]).unwrap();
    let run = |shard: &str| {
        gpu_style(
            &dir,
            &[
                "transfer",
                "--cpu",
                "--no-foot-lock",
                "--content",
                "takes",
                "--recursive",
                "--style",
                "styles",
                "-o",
                "out",
                "--shard",
                shard,
            ],
        )
    };
    for shard in ["0/2", "1/2"] {
        let o = run(shard);
        let err = stderr(&o);
        // the bad clip's pairs fail the shard that holds them, and nothing else
        if !o.status.success() {
            assert!(
                err.contains("cut") && err.contains("pairs failed") && !err.contains("panicked"),
                "{err}"
            );
        }
    }
    let merged = dir.join("merged.jsonl");
    let o = gpu_style(
        &dir,
        &[
            "manifest",
            "merge",
            "out/manifest.shard-0-of-2.jsonl",
            "out/manifest.shard-1-of-2.jsonl",
            "-o",
            "merged.jsonl",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let lines = manifest_lines(&merged);
    assert_eq!(lines.len(), 8, "4 contents × 2 styles, each once");
    let failed: Vec<_> = lines.iter().filter(|l| !l.ok()).collect();
    assert_eq!(failed.len(), 2, "the cut clip's two pairs");
    assert!(failed.iter().all(|l| l.content.contains("cut.bvh")
        && l.error.as_deref().is_some_and(|e| e.contains("cut.bvh"))));
    for l in lines.iter().filter(|l| l.ok()) {
        let out = Clip::read(&dir.join(&l.output), None).unwrap();
        assert_eq!(l.frames, Some(out.frames()), "{}", l.output);
        let (o, c) = (l.output_figures.as_ref().unwrap(), l.content_figures.as_ref().unwrap());
        assert!(
            o.fv_cm_per_frame.is_finite() && c.stance.iter().all(|s| (0.0..=1.0).contains(s)),
            "{l:?}"
        );
    }
    assert!(
        dir.join("out/sub/vieux pas é__limping.bvh").is_file(),
        "sub-folders and unicode names are kept"
    );
    // a rerun, without the bad clip, does nothing; a deleted output is redone alone
    std::fs::remove_file(dir.join("takes/cut.bvh")).unwrap();
    for shard in ["0/2", "1/2"] {
        let o = run(shard);
        assert!(
            o.status.success() && String::from_utf8_lossy(&o.stdout).contains("0 to transfer"),
            "{shard}: {}",
            String::from_utf8_lossy(&o.stdout)
        );
    }
    std::fs::remove_file(dir.join("out/neutral walk__proud.bvh")).unwrap();
    let before: usize = ["0", "1"]
        .iter()
        .map(|i| manifest_lines(&dir.join(format!("out/manifest.shard-{i}-of-2.jsonl"))).len())
        .sum();
    let outs: Vec<String> = ["0/2", "1/2"]
        .iter()
        .map(|s| String::from_utf8_lossy(&run(s).stdout).into_owned())
        .collect();
    assert_eq!(outs.iter().filter(|o| o.contains("1 to transfer")).count(), 1, "{outs:?}");
    let after: usize = ["0", "1"]
        .iter()
        .map(|i| manifest_lines(&dir.join(format!("out/manifest.shard-{i}-of-2.jsonl"))).len())
        .sum();
    assert_eq!(after, before + 1, "one new line, for the one pair redone");
    assert!(dir.join("out/neutral walk__proud.bvh").is_file());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_killed_library_run_leaves_no_partial_output() {
    let dir = scratch("library-kill");
    let files: Vec<(String, String)> = (0..6)
        .map(|i| {
            (
                ["synth_neutral.bvh", "synth_old.bvh", "synth_bouncy.bvh"][i % 3].to_string(),
                format!("take{i}.bvh"),
            )
        })
        .collect();
    let refs: Vec<(&str, &str)> = files.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect();
    library(&dir, "takes", &refs);
    let args = ["transfer", "--cpu", "--content", "takes", "-o", "out"];
    let mut child = Command::new(env!("CARGO_BIN_EXE_gpu-style"))
        .current_dir(&dir)
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // kill it as soon as it has written something, mid-run
    let started = std::time::Instant::now();
    while started.elapsed().as_secs() < 120 {
        let written = std::fs::read_dir(dir.join("out"))
            .map(|d| d.flatten().any(|e| e.path().extension().is_some_and(|x| x == "bvh")))
            .unwrap_or(false);
        if written || child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let _ = child.kill();
    let _ = child.wait();
    // every .bvh there is whole
    for e in std::fs::read_dir(dir.join("out")).unwrap().flatten() {
        if e.path().extension().is_some_and(|x| x == "bvh") {
            let clip = Clip::read(&e.path(), None)
                .unwrap_or_else(|err| panic!("{}: a partial output: {err}", e.path().display()));
            assert_eq!(clip.frames(), 90, "{}", e.path().display());
        }
    }
    // the rerun finishes the job, and no temporary file is left
    let o = gpu_style(&dir, &args);
    assert!(o.status.success(), "{}", stderr(&o));
    let names: Vec<String> = std::fs::read_dir(dir.join("out"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.iter().filter(|n| n.ends_with(".bvh")).count(), 6, "{names:?}");
    assert!(!names.iter().any(|n| n.ends_with(".tmp")), "{names:?}");
    let lines = manifest_lines(&dir.join("out/manifest.jsonl"));
    let mut outputs: Vec<&str> =
        lines.iter().filter(|l| l.ok()).map(|l| l.output.as_str()).collect();
    outputs.sort_unstable();
    outputs.dedup();
    assert_eq!(outputs.len(), 6, "every output recorded once: {lines:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn f16_training_scales_the_loss_of_every_network() {
    // f_δ, the generator and the classifier (and the manifold, as f_δ) train with f16 matmuls
    // under dynamic loss scaling (f32 weights and moments). Adapters without SHADER_F16 never
    // take the f16 kernel, and train in f32.
    let dir = scratch("f16-training");
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_gpu-style"))
            .current_dir(&dir)
            .args(args)
            .env("GPU_STYLE_F16", "matmul")
            .output()
            .expect("the gpu-style binary runs")
    };
    let o =
        run(&["train", "contact", "--epochs", "1", "--max-steps", "2", "--out", "f.safetensors"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(dir.join("f.safetensors").exists(), "no checkpoint");
    let f16 = err.contains("dynamic loss scaling");
    if !f16 {
        eprintln!("NOTE: this adapter has no SHADER_F16, so the f16 matmul does not apply");
    }
    // from a folder of its own, on the built-in synthetic set: the shipped synthetic manifold
    // and f_δ are found without being named
    let o = run(&["train", "transfer", "--steps", "2", "--out", "g.safetensors"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(dir.join("g.safetensors").exists(), "no generator checkpoint");
    assert_eq!(err.contains("dynamic loss scaling"), f16, "{err}");
    let o = run(&["train", "classifier", "--steps", "2", "--out", "c.safetensors"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(dir.join("c.safetensors").exists(), "no classifier checkpoint");
    assert_eq!(err.contains("dynamic loss scaling"), f16, "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
