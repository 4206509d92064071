//! A short mutation fuzz of the BVH reader, the role mapping and the pipeline behind them:
//! seeded mutations of the shipped example clips (tokens replaced by odd numbers, NaN and huge
//! values, lines deleted, duplicated or truncated, names changed), each read end to end. None
//! may panic, and each must finish or fail with an error naming the file. The budget is a few
//! seconds, so that CI runs it every time; `GPU_STYLE_FUZZ_CASES` runs more.
use std::panic::{catch_unwind, AssertUnwindSafe};

use gpu_style::motion::bvh::Bvh;
use gpu_style::motion::clip::Clip;
use gpu_style::motion::features;
use gpu_style::rng::Rng;

const ODD_TOKENS: [&str; 14] = [
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "0",
    "-0",
    "1e-320",
    "99999999999",
    "}",
    "{",
    "JOINT",
    "End",
    "CHANNELS",
];

fn mutate(text: &str, rng: &mut Rng) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    for _ in 0..1 + rng.below(4) {
        if lines.is_empty() {
            break;
        }
        let k = rng.below(lines.len());
        match rng.below(6) {
            0 => {
                lines.remove(k);
            }
            1 => {
                let l = lines[k].clone();
                lines.insert(k, l);
            }
            2 => {
                let cut = rng.below(lines[k].len() + 1);
                let cut = (0..=cut).rev().find(|&c| lines[k].is_char_boundary(c)).unwrap_or(0);
                lines[k].truncate(cut);
            }
            3 => {
                let mut words: Vec<String> =
                    lines[k].split_whitespace().map(String::from).collect();
                if !words.is_empty() {
                    let w = rng.below(words.len());
                    words[w] = ODD_TOKENS[rng.below(ODD_TOKENS.len())].to_string();
                    lines[k] = words.join(" ");
                }
            }
            4 => lines.truncate(k.max(1)),
            _ => {
                // renames a joint, which the role mapping must survive or refuse
                if let Some(l) = lines
                    .iter_mut()
                    .filter(|l| l.trim_start().starts_with("JOINT"))
                    .nth(rng.below(8))
                {
                    *l = format!("JOINT j{}", rng.below(1000));
                }
            }
        }
    }
    lines.join("\n")
}

#[test]
fn mutated_clips_never_panic() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/clips");
    let seeds: Vec<String> = ["synth_neutral.bvh", "synth_limping.bvh"]
        .iter()
        .map(|f| std::fs::read_to_string(format!("{dir}/{f}")).unwrap())
        .collect();
    let cases: usize =
        std::env::var("GPU_STYLE_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(3000);
    let mut rng = Rng::new(20261219);
    let (mut read, mut refused) = (0, 0);
    for case in 0..cases {
        let text = mutate(&seeds[case % seeds.len()], &mut rng);
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            let bvh = Bvh::parse("fuzz.bvh", &text)?;
            let clip = Clip::from_bvh(&bvh, None, "fuzz.bvh")?;
            let (clip, poses, _, _) = features::prepare(clip);
            let _ = features::encode(&clip, &poses);
            let _ = gpu_style::motion::contact::foot_contacts(&clip.skeleton, &poses);
            Ok::<(), gpu_style::Error>(())
        }));
        match outcome {
            Ok(Ok(())) => read += 1,
            Ok(Err(e)) => {
                assert!(
                    e.to_string().contains("fuzz.bvh"),
                    "case {case}: the error names the file: {e}"
                );
                refused += 1;
            }
            Err(_) => panic!("case {case} panicked; its text:\n{}", &text[..text.len().min(4000)]),
        }
    }
    eprintln!("fuzz: {cases} mutated clips, {read} read, {refused} refused with a named error");
    assert!(read > 0 && refused > 0, "the mutations exercise both outcomes");
}
