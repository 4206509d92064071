use gpu_style::motion::{clip::Clip, contact, features};
fn main() {
    for e in std::fs::read_dir("/usr/share/assimp/models/BVH").unwrap() {
        let p = e.unwrap().path();
        if p.extension().map_or(true, |x| x != "bvh") { continue; }
        match Clip::read(&p, None) {
            Err(err) => println!("{}: ERROR {err}", p.display()),
            Ok(clip) => {
                let fps = clip.fps;
                let (clip, poses, units, floor) = features::prepare(clip);
                let f = features::encode(&clip, &poses);
                let rec = features::decode(&f, &clip, features::Reconstruction::Rotation);
                let pos = features::positions(&rec);
                let max = pos.iter().zip(&poses).flat_map(|(a, b)| a.iter().zip(&b.positions).map(|(x, y)| (*x - *y).length())).fold(0.0, f64::max);
                let c = contact::foot_contacts(&clip.skeleton, &poses);
                println!("{}: {} joints, fps {fps:.1}→30, {} frames, unit {} (height {:.1}), floor {floor:.1}, rot err {max:.1e}, stance {:?}", p.file_name().unwrap().to_string_lossy(), clip.skeleton.len(), clip.frames(), units.unit, units.height_in_file_units, contact::stance_stats(&c));
            }
        }
    }
}
