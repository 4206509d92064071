//! The documentation a reader meets: the README stays a short guide, and nothing in the
//! repository narrates who worked on it or when (history belongs in git and CHANGELOG.md).
use std::path::Path;

const README_MAX_LINES: usize = 300;

#[test]
fn the_readme_stays_a_short_guide() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let lines = std::fs::read_to_string(root.join("README.md")).unwrap().lines().count();
    assert!(lines <= README_MAX_LINES, "README.md has {lines} lines; the rest belongs in docs/");
}

/// Every tracked text file but the changelog, searched for words that tell the project's
/// history rather than describe the software.
#[test]
fn no_file_narrates_its_history() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let listed = std::process::Command::new("git").arg("ls-files").current_dir(root).output();
    let Some(listed) = listed.ok().filter(|o| o.status.success()) else {
        eprintln!("NOTE: not a git checkout; the narration check did not run");
        return;
    };
    // spelled in pieces, so that this file does not match its own search
    let words = [concat!("ses", "sion"), concat!("earlier", " we"), concat!("work", " period")];
    let mut found = Vec::new();
    for file in String::from_utf8_lossy(&listed.stdout).lines() {
        let is_text = [".md", ".rs", ".sh", ".wgsl", ".toml", ".py", ".json"]
            .iter()
            .any(|e| file.ends_with(e))
            || file.starts_with(".ci/");
        // the changelog is history by design
        if !is_text || file == "CHANGELOG.md" || file.starts_with("golden/") {
            continue;
        }
        let Ok(text) = std::fs::read_to_string(root.join(file)) else { continue };
        for (n, line) in text.lines().enumerate() {
            let lower = line.to_lowercase();
            if words.iter().any(|w| lower.contains(w)) {
                found.push(format!("{file}:{}: {}", n + 1, line.trim()));
            }
        }
    }
    assert!(found.is_empty(), "lines narrating the project's history:\n{}", found.join("\n"));
}

/// The GPU backend's variables are read in one place (`GpuOptions::from_env`), and the README
/// lists every one of them.
#[test]
fn gpu_variables_are_read_once_and_listed() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    for (name, _) in gpu_style::backend::gpu::options::VARIABLES {
        assert!(readme.contains(name), "README.md does not list {name}");
    }
    let mut readers = Vec::new();
    let mut stack = vec![root.join("src")];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs")
                && !p.ends_with("backend/gpu/options.rs")
            {
                let text = std::fs::read_to_string(&p).unwrap();
                for (name, _) in gpu_style::backend::gpu::options::VARIABLES {
                    if text.contains(&format!("var_os(\"{name}\")"))
                        || text.contains(&format!("var(\"{name}\")"))
                    {
                        readers.push(format!("{} reads {name}", p.display()));
                    }
                }
            }
        }
    }
    assert!(readers.is_empty(), "GPU options read outside GpuOptions::from_env: {readers:?}");
}
