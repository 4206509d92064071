//! `gpu-style view`: one self-contained HTML page (the data inline, no network) with a 3D
//! skeleton player per clip side by side (drag to turn the camera), play, pause, a scrub bar and
//! speed, and the contact timelines under the players with the current frame marked. The page
//! reports script errors and how much of its canvas is drawn in elements a headless browser's
//! DOM dump shows (`#errors`, `data-ink`), which `tests/viewer.rs` reads; `#frame=N` in the
//! address opens it paused at frame N.
use serde::Serialize;

use crate::motion::clip::Clip;
use crate::motion::contact::foot_contacts;
use crate::motion::skeleton::Role;

/// One clip for the page: prepared (cm, 30 fps, floor at 0).
#[derive(Serialize)]
pub struct ViewerClip {
    pub title: String,
    pub parents: Vec<i64>,
    pub hips: usize,
    /// [frame][joint * 3 + axis], cm, rounded to 0.1
    pub positions: Vec<Vec<f32>>,
    /// [frame] = [left, right]
    pub contacts: Vec<[u8; 2]>,
    /// joints not drawn: those above the hips
    pub hidden: Vec<bool>,
    /// each joint's side: 0 left, 1 right, 2 the spine
    pub sides: Vec<u8>,
    /// the left and right toe joints, where the contact dots go
    pub toes: [usize; 2],
}

impl ViewerClip {
    pub fn new(title: &str, clip: &Clip) -> ViewerClip {
        let s = &clip.skeleton;
        let poses = clip.poses();
        let hips = s.role(Role::Hips);
        let mut hidden = vec![false; s.len()];
        for j in s.above_hips() {
            hidden[j] = true;
        }
        ViewerClip {
            title: title.to_string(),
            parents: s.parents.iter().map(|p| p.map_or(-1, |p| p as i64)).collect(),
            hips,
            positions: poses
                .iter()
                .map(|p| {
                    p.positions
                        .iter()
                        .flat_map(|q| [q.x, q.y, q.z].map(|v| (v * 10.0).round() as f32 / 10.0))
                        .collect()
                })
                .collect(),
            contacts: foot_contacts(s, &poses).iter().map(|c| [c[0] as u8, c[1] as u8]).collect(),
            hidden,
            sides: s
                .body_parts()
                .into_iter()
                .map(|p| match p {
                    0 | 3 => 0,
                    1 | 4 => 1,
                    _ => 2,
                })
                .collect(),
            toes: [s.role(Role::LeftToe), s.role(Role::RightToe)],
        }
    }
}

/// The page, with `clips` inline.
pub fn page(clips: &[ViewerClip]) -> String {
    let data = serde_json::to_string(clips).unwrap_or_else(|_| "[]".into()).replace("</", "<\\/");
    PAGE.replace("/*DATA*/[]", &data)
}

const PAGE: &str = r##"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>gpu-style viewer</title>
<style>
body { font-family: sans-serif; margin: 12px; color: #282830; background: #fff; }
#players { display: flex; gap: 8px; flex-wrap: wrap; }
.panel { border: 1px solid #ddd; }
.panel h3 { margin: 0; padding: 6px 8px; font-size: 14px; background: #eeeef2; font-weight: normal; }
#controls { margin: 8px 0; display: flex; gap: 10px; align-items: center; }
#scrub { width: 480px; }
#errors { color: #b00; }
</style></head>
<body>
<div id="players"></div>
<div id="controls">
 <button id="play">pause</button>
 <input id="scrub" type="range" min="0" value="0">
 <span id="counter"></span>
 <label>speed <select id="speed"><option>0.25</option><option>0.5</option><option selected>1</option><option>2</option></select></label>
 <span>drag a player to turn the camera; red: left side and left-foot contact, blue: right</span>
</div>
<canvas id="timeline" width="960" height="60"></canvas>
<pre id="errors"></pre>
<div id="status" data-ink="0" data-frame="0"></div>
<script>
const errors = document.getElementById('errors');
window.addEventListener('error', e => { errors.textContent += (e.message || String(e)) + '\n'; });
const clips = /*DATA*/[];
const W = 480, H = 420;
const frames = Math.max(1, ...clips.map(c => c.positions.length));
let frame = 0, playing = true, yaw = 35 * Math.PI / 180, pitch = 20 * Math.PI / 180, last = null;
const m = location.hash.match(/frame=(\d+)/);
if (m) { frame = Math.min(frames - 1, parseInt(m[1])); playing = false; }
const players = document.getElementById('players');
const canvases = clips.map(c => {
  const p = document.createElement('div'); p.className = 'panel';
  const h = document.createElement('h3'); h.textContent = c.title; p.appendChild(h);
  const cv = document.createElement('canvas'); cv.width = W; cv.height = H; p.appendChild(cv);
  players.appendChild(p);
  let drag = null;
  cv.addEventListener('pointerdown', e => { drag = [e.clientX, e.clientY]; });
  window.addEventListener('pointerup', () => { drag = null; });
  cv.addEventListener('pointermove', e => {
    if (!drag) return;
    yaw += (e.clientX - drag[0]) * 0.01; pitch = Math.max(-0.2, Math.min(1.4, pitch + (e.clientY - drag[1]) * 0.01));
    drag = [e.clientX, e.clientY]; draw();
  });
  return cv;
});
// one scale per clip: the body's reach around the floor point under the hips, over all frames
function project(x, y, z) {
  const X = x * Math.cos(yaw) - z * Math.sin(yaw), Z = x * Math.sin(yaw) + z * Math.cos(yaw);
  return [X, y * Math.cos(pitch) - Z * Math.sin(pitch)];
}
const scales = clips.map(c => {
  let top = 1;
  for (const p of c.positions) for (let j = 0; j < p.length / 3; j++) if (!c.hidden[j]) top = Math.max(top, p[3 * j + 1]);
  return 0.8 * H / (top * 1.25);
});
function drawClip(ctx, c, k) {
  const f = Math.min(frame, c.positions.length - 1), p = c.positions[f], s = scales[k];
  const hx = p[3 * c.hips], hz = p[3 * c.hips + 2];
  const [cx, cy] = project(hx, 0, hz);
  const px = (x, y, z) => { const [a, b] = project(x, y, z); return [W / 2 + (a - cx) * s, H * 0.82 - (b - cy) * s]; };
  ctx.fillStyle = '#fff'; ctx.fillRect(0, 0, W, H);
  // the floor: a 50 cm grid around the hips
  ctx.strokeStyle = '#cdcdd2'; ctx.lineWidth = 1;
  const g = 50, gx = Math.round(hx / g) * g, gz = Math.round(hz / g) * g;
  for (let i = -3; i <= 3; i++) {
    let a = px(gx + i * g, 0, gz - 3 * g), b = px(gx + i * g, 0, gz + 3 * g);
    ctx.beginPath(); ctx.moveTo(...a); ctx.lineTo(...b); ctx.stroke();
    a = px(gx - 3 * g, 0, gz + i * g); b = px(gx + 3 * g, 0, gz + i * g);
    ctx.beginPath(); ctx.moveTo(...a); ctx.lineTo(...b); ctx.stroke();
  }
  ctx.lineWidth = 3; ctx.lineCap = 'round';
  for (let j = 0; j < c.parents.length; j++) {
    const q = c.parents[j];
    if (q < 0 || c.hidden[q]) continue;
    ctx.strokeStyle = ['#b4705f', '#5f7fb4', '#3a3a46'][c.sides[j]];
    ctx.beginPath(); ctx.moveTo(...px(p[3 * q], p[3 * q + 1], p[3 * q + 2])); ctx.lineTo(...px(p[3 * j], p[3 * j + 1], p[3 * j + 2])); ctx.stroke();
  }
  const feet = c.contacts[f] || [0, 0];
  ['#c83c28', '#285ac8'].forEach((col, side) => {
    if (!feet[side]) return;
    const t = c.toes[side];
    const [a, b] = px(p[3 * t], 0, p[3 * t + 2]);
    ctx.fillStyle = col; ctx.beginPath(); ctx.arc(a, b, 6, 0, 2 * Math.PI); ctx.fill();
  });
}
const timeline = document.getElementById('timeline');
timeline.height = 22 * clips.length + 8;
function drawTimeline() {
  const t = timeline.getContext('2d');
  t.fillStyle = '#fff'; t.fillRect(0, 0, timeline.width, timeline.height);
  const sx = timeline.width / frames;
  clips.forEach((c, k) => {
    c.contacts.forEach((v, f) => {
      ['#c83c28', '#285ac8'].forEach((col, side) => {
        t.fillStyle = v[side] ? col : '#e6e6ea';
        t.fillRect(f * sx, 4 + 22 * k + 10 * side, Math.max(1, sx), 8);
      });
    });
  });
  t.fillStyle = '#000'; t.fillRect(frame * sx, 0, 2, timeline.height);
}
const scrub = document.getElementById('scrub'), counter = document.getElementById('counter');
scrub.max = frames - 1;
scrub.addEventListener('input', () => { frame = parseInt(scrub.value); playing = false; document.getElementById('play').textContent = 'play'; draw(); });
document.getElementById('play').addEventListener('click', () => { playing = !playing; document.getElementById('play').textContent = playing ? 'pause' : 'play'; });
document.getElementById('play').textContent = playing ? 'pause' : 'play';
function draw() {
  canvases.forEach((cv, k) => drawClip(cv.getContext('2d'), clips[k], k));
  drawTimeline();
  scrub.value = frame;
  counter.textContent = 'frame ' + (frame + 1) + ' / ' + frames + '  ' + (frame / 30).toFixed(2) + ' s';
  // for tests: how much of the first player is drawn, and which frame it shows
  let ink = 0;
  if (canvases.length) {
    const d = canvases[0].getContext('2d').getImageData(0, 0, W, H).data;
    let hash = 0;
    for (let i = 0; i < d.length; i += 4) { if (d[i] < 250 || d[i + 1] < 250 || d[i + 2] < 250) { ink++; hash = (hash * 31 + i) % 1000000007; } }
    document.getElementById('status').dataset.hash = hash;
  }
  const st = document.getElementById('status'); st.dataset.ink = ink; st.dataset.frame = frame;
}
function tick(now) {
  if (last !== null && playing) {
    frame = (frame + Math.max(1, Math.round((now - last) / 1000 * 30 * parseFloat(document.getElementById('speed').value)))) % frames;
  }
  last = now;
  draw();
  requestAnimationFrame(tick);
}
draw();
requestAnimationFrame(tick);
</script></body></html>
"##;
