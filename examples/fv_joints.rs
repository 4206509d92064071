//! Fv of each foot joint of a clip (diagnostic): weighted slide, counted frames, mean height.
use gpu_style::eval::motion_metrics::skating_weight;
use gpu_style::motion::clip::Clip;
use gpu_style::motion::features;
use gpu_style::motion::skeleton::Role;
fn main() {
    for p in std::env::args().skip(1) {
        let c = Clip::read(std::path::Path::new(&p), None).unwrap();
        let (c, poses, _, _) = features::prepare(c);
        let s = &c.skeleton;
        let mut line = format!("{p}:");
        for r in [Role::LeftAnkle, Role::LeftToe, Role::RightAnkle, Role::RightToe] {
            let j = s.role(r);
            let (mut slide, mut n, mut wsum) = (0.0, 0, 0.0);
            let mut hs: Vec<f64> = poses.iter().map(|q| q.positions[j].y).collect();
            for t in 0..poses.len() - 1 {
                let (a, b) = (poses[t].positions[j], poses[t + 1].positions[j]);
                let w = skating_weight(a.y);
                if w > 0.0 {
                    slide += ((b.x - a.x).powi(2) + (b.z - a.z).powi(2)).sqrt() * w;
                    n += 1;
                    wsum += w;
                }
            }
            hs.sort_by(f64::total_cmp);
            line += &format!(
                "  {r:?}: slide {:.1} n {n} w {:.0} p5h {:.2}",
                slide,
                wsum,
                hs[hs.len() / 20]
            );
        }
        println!("{line}");
    }
}
