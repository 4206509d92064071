use gpu_style::motion::{clip::Clip, contact, features};
fn main() {
    let dir = std::path::Path::new("target/data/bandai-namco-2-locomotion/data");
    for name in ["dataset-2_walk_normal_001.bvh", "dataset-2_run_feminine_021.bvh", "dataset-2_walk_elderly_002.bvh", "dataset-2_walk-turn-left_active_041.bvh"] {
        let path = dir.join(name);
        if !path.exists() { println!("skip {name}"); continue; }
        let clip = Clip::read(&path, None).unwrap();
        let (clip, poses, units, floor) = features::prepare(clip);
        let f = features::encode(&clip, &poses);
        for m in [features::Reconstruction::Rotation, features::Reconstruction::Position, features::Reconstruction::Velocity] {
            let rec = features::decode(&f, &clip, m);
            let p = features::positions(&rec);
            let mut max = 0.0f64; let mut sum = 0.0; let mut n = 0.0;
            for (a, b) in p.iter().zip(&poses) { for (x, y) in a.iter().zip(&b.positions) { let e = (*x - *y).length(); max = max.max(e); sum += e; n += 1.0; } }
            println!("{name}: {m:?} max err {max:.2e} cm mean {:.2e}", sum / n);
        }
        let c = contact::foot_contacts(&clip.skeleton, &poses);
        println!("  frames {} units {:?} floor {floor:.2} stance {:?}", clip.frames(), units.unit, contact::stance_stats(&c));
    }
}
