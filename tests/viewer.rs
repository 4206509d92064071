//! `gpu-style view` in a real browser: Debian's chromium, headless, loads the page opened at
//! two frames. The page must raise no script error, its first player must be drawn, and the
//! drawing must change between the frames. Without chromium (scripts/install-deps.sh installs
//! it where apt can) the test says so and does not run.
use std::path::Path;
use std::process::Command;

fn chromium() -> Option<&'static str> {
    ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find(|b| Command::new(b).arg("--version").output().is_ok_and(|o| o.status.success()))
}

/// The page's `#status` and `#errors` after load, from chromium's DOM dump.
fn load(browser: &str, page: &Path, frame: usize) -> (String, u64, String) {
    let url = format!("file://{}#frame={frame}", page.display());
    let o = Command::new(browser)
        .args([
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--virtual-time-budget=3000",
            "--dump-dom",
            &url,
        ])
        .output()
        .expect("chromium runs");
    let dom = String::from_utf8_lossy(&o.stdout).to_string();
    let status = dom
        .lines()
        .find(|l| l.contains("id=\"status\""))
        .unwrap_or_else(|| panic!("no #status in the page's DOM:\n{dom}"))
        .to_string();
    let attr = |name: &str| {
        status
            .split(&format!("{name}=\""))
            .nth(1)
            .and_then(|r| r.split('"').next())
            .unwrap_or("")
            .to_string()
    };
    let errors = dom
        .split("<pre id=\"errors\">")
        .nth(1)
        .and_then(|r| r.split("</pre>").next())
        .unwrap_or("")
        .to_string();
    (errors, attr("data-ink").parse().unwrap_or(0), attr("data-hash"))
}

#[test]
fn the_viewer_plays_in_a_real_browser() {
    let Some(browser) = chromium() else {
        eprintln!("NOTE: chromium is not installed (scripts/install-deps.sh installs it); the viewer test did not run");
        return;
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("gpu-style-viewer-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let page = dir.join("view.html");
    let o = Command::new(env!("CARGO_BIN_EXE_gpu-style"))
        .current_dir(root)
        .args([
            "view",
            "assets/clips/synth_neutral.bvh",
            "assets/clips/synth_proud.bvh",
            "--roles",
            "content,style",
            "-o",
            page.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "view failed: {}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&page).unwrap();
    assert!(
        !text.contains("http://") && !text.contains("https://") && !text.contains("<script src"),
        "the page must load nothing from the network"
    );
    let (errors_a, ink_a, hash_a) = load(browser, &page, 0);
    let (errors_b, ink_b, hash_b) = load(browser, &page, 40);
    eprintln!("frame 0: {ink_a} pixels drawn (hash {hash_a}); frame 40: {ink_b} (hash {hash_b})");
    assert!(
        errors_a.trim().is_empty() && errors_b.trim().is_empty(),
        "script errors: {errors_a} {errors_b}"
    );
    assert!(ink_a > 1000 && ink_b > 1000, "the player is blank ({ink_a}, {ink_b} pixels drawn)");
    assert_ne!(hash_a, hash_b, "the player shows the same picture at frames 0 and 40");
    let _ = std::fs::remove_dir_all(&dir);
}
