use gpu_style::motion::dataset::{self, Layout};
fn main() {
    let dir = dataset::shared_bandai(std::path::Path::new(".")).unwrap().unwrap();
    let entries = dataset::list_clips(&dir, &Layout::BandaiNamco).unwrap();
    let cache = std::env::temp_dir().join("gs-cache-probe");
    let _ = std::fs::remove_dir_all(&cache);
    let d = dataset::load(&entries, None, Some(&cache)).unwrap();
    let frames: usize = d.clips.iter().map(|c| c.frames).sum();
    println!("{} clips, {} frames, {} skipped, {:.2} s cold", d.clips.len(), frames, d.skipped.len(), d.seconds);
    let d2 = dataset::load(&entries, None, Some(&cache)).unwrap();
    println!("reload {:.2} s, {} cache hits", d2.seconds, d2.cache_hits);
    let test = d.clips.iter().filter(|c| c.split == dataset::Split::Test).count();
    println!("test split {test}");
    for s in d.skipped.iter().take(3) { println!("skipped: {s}"); }
}
