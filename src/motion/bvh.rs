//! BVH reading and writing. Our own parser rather than bvh_anim's so that every error names the
//! file and line, and so that malformed numbers, counts and hierarchies are caught before they
//! reach the math. Any channel layout is accepted (3 or 6 channels, any Euler order, position
//! channels on any joint), with End Sites and any frame time.
use std::fmt::Write as _;
use std::path::Path;

use glam::{DQuat, DVec3, EulerRot};

use crate::error::{Error, Result};

/// Frame counts above this are refused as absurd (about 9 hours at 120 fps).
pub const MAX_FRAMES: usize = 4_000_000;
/// Frame times outside 1/1000 s to 1 s are refused (1 to 1000 fps).
pub const MIN_FRAME_TIME_S: f64 = 0.001;
pub const MAX_FRAME_TIME_S: f64 = 1.0;
/// The longest clip read: 3 hours, 324,000 frames at the pipeline's 30 fps.
pub const MAX_DURATION_S: f64 = 3.0 * 3600.0;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    Xposition,
    Yposition,
    Zposition,
    Xrotation,
    Yrotation,
    Zrotation,
}

impl Channel {
    fn parse(s: &str) -> Option<Channel> {
        Some(match s.to_ascii_lowercase().as_str() {
            "xposition" => Channel::Xposition,
            "yposition" => Channel::Yposition,
            "zposition" => Channel::Zposition,
            "xrotation" => Channel::Xrotation,
            "yrotation" => Channel::Yrotation,
            "zrotation" => Channel::Zrotation,
            _ => return None,
        })
    }
    fn name(self) -> &'static str {
        match self {
            Channel::Xposition => "Xposition",
            Channel::Yposition => "Yposition",
            Channel::Zposition => "Zposition",
            Channel::Xrotation => "Xrotation",
            Channel::Yrotation => "Yrotation",
            Channel::Zrotation => "Zrotation",
        }
    }
    fn is_rotation(self) -> bool {
        matches!(self, Channel::Xrotation | Channel::Yrotation | Channel::Zrotation)
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct BvhJoint {
    pub name: String,
    pub parent: Option<usize>,
    pub offset: DVec3,
    pub channels: Vec<Channel>,
    /// The End Site's offset, if the joint has one.
    pub end_site: Option<DVec3>,
}

impl BvhJoint {
    /// The Euler order of the rotation channels, e.g. ZXY for "Zrotation Xrotation Yrotation".
    pub fn euler_order(&self) -> Option<EulerRot> {
        let axes: String = self
            .channels
            .iter()
            .filter(|c| c.is_rotation())
            .map(|c| match c {
                Channel::Xrotation => 'X',
                Channel::Yrotation => 'Y',
                _ => 'Z',
            })
            .collect();
        Some(match axes.as_str() {
            "XYZ" => EulerRot::XYZ,
            "XZY" => EulerRot::XZY,
            "YXZ" => EulerRot::YXZ,
            "YZX" => EulerRot::YZX,
            "ZXY" => EulerRot::ZXY,
            "ZYX" => EulerRot::ZYX,
            _ => return None,
        })
    }
}

/// A parsed BVH file: hierarchy plus raw channel values per frame, in file order.
#[derive(Clone, Debug, PartialEq)]
pub struct Bvh {
    pub joints: Vec<BvhJoint>,
    pub frame_time: f64,
    /// frames × (sum of channel counts)
    pub values: Vec<Vec<f64>>,
}

struct Lexer<'a> {
    path: &'a str,
    tokens: Vec<(usize, &'a str)>,
    pos: usize,
}

impl<'a> Lexer<'a> {
    fn new(path: &'a str, text: &'a str) -> Self {
        let tokens = text
            .lines()
            .enumerate()
            .flat_map(|(i, l)| l.split_whitespace().map(move |t| (i + 1, t)))
            .collect();
        Lexer { path, tokens, pos: 0 }
    }
    fn line(&self) -> usize {
        self.tokens.get(self.pos).or(self.tokens.last()).map_or(1, |t| t.0)
    }
    fn err(&self, msg: impl std::fmt::Display) -> Error {
        Error::Invalid(format!("{}:{}: {msg}", self.path, self.line()))
    }
    /// A token as an error message shows it: control bytes escaped, at most 40 characters.
    fn shown(t: &str) -> String {
        let mut s: String = t.chars().take(40).flat_map(char::escape_debug).collect();
        if t.chars().count() > 40 {
            s.push_str(&format!("… ({} bytes)", t.len()));
        }
        s
    }
    fn next(&mut self, what: &str) -> Result<&'a str> {
        let t = self
            .tokens
            .get(self.pos)
            .ok_or_else(|| self.err(format!("file ends where {what} was expected (truncated?)")))?;
        self.pos += 1;
        Ok(t.1)
    }
    fn expect(&mut self, word: &str) -> Result<()> {
        let t = self.next(&format!("'{word}'"))?;
        if !t.eq_ignore_ascii_case(word) {
            self.pos -= 1;
            return Err(self.err(format!("expected '{word}', found '{}'", Self::shown(t))));
        }
        Ok(())
    }
    fn number(&mut self, what: &str) -> Result<f64> {
        let t = self.next(what)?;
        let v: f64 = t.parse().map_err(|_| {
            self.pos -= 1;
            self.err(format!("'{}' is not a number ({what})", Self::shown(t)))
        })?;
        if !v.is_finite() {
            self.pos -= 1;
            return Err(
                self.err(format!("{what} is {}; BVH values must be finite", Self::shown(t)))
            );
        }
        Ok(v)
    }
    fn vec3(&mut self, what: &str) -> Result<DVec3> {
        Ok(DVec3::new(self.number(what)?, self.number(what)?, self.number(what)?))
    }
}

impl Bvh {
    pub fn read(path: &Path) -> Result<Bvh> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let shown = path.display().to_string();
        let text = std::str::from_utf8(&bytes).map_err(|e| {
            let line = bytes[..e.valid_up_to()].iter().filter(|&&b| b == b'\n').count() + 1;
            Error::Invalid(format!("{shown}:{line}: not UTF-8 text (a BVH file is text)"))
        })?;
        Bvh::parse(&shown, text)
    }

    /// Parses BVH text; `path` only labels errors.
    pub fn parse(path: &str, text: &str) -> Result<Bvh> {
        // editors on Windows start UTF-8 files with a byte-order mark
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lx = Lexer::new(path, text);
        lx.expect("HIERARCHY")?;
        let mut joints: Vec<BvhJoint> = Vec::new();
        let first = lx.next("ROOT")?;
        if !first.eq_ignore_ascii_case("ROOT") {
            lx.pos -= 1;
            return Err(lx.err(if first.eq_ignore_ascii_case("MOTION") {
                "empty hierarchy: no ROOT joint".to_string()
            } else {
                format!("expected 'ROOT', found '{}'", Lexer::shown(first))
            }));
        }
        parse_joint(&mut lx, &mut joints, None)?;
        // after the one root's hierarchy, the motion section must follow
        let t = lx.next("'MOTION'")?;
        if t.eq_ignore_ascii_case("ROOT") {
            return Err(lx.err("more than one ROOT; only single-rooted skeletons are supported"));
        }
        if !t.eq_ignore_ascii_case("MOTION") {
            lx.pos -= 1;
            return Err(lx.err(format!("expected 'MOTION', found '{}'", Lexer::shown(t))));
        }
        let mut names = std::collections::HashSet::new();
        for j in &joints {
            if !names.insert(j.name.as_str()) {
                return Err(Error::Invalid(format!("{path}: duplicate joint name '{}'", j.name)));
            }
        }
        lx.expect("Frames:")?;
        let frames_f = lx.number("frame count")?;
        if frames_f < 0.0 || frames_f.fract() != 0.0 {
            return Err(lx.err(format!("frame count {frames_f} is not a whole number")));
        }
        let frames = frames_f as usize;
        if frames > MAX_FRAMES {
            return Err(lx.err(format!("frame count {frames} is absurd (more than {MAX_FRAMES})")));
        }
        lx.expect("Frame")?;
        lx.expect("Time:")?;
        let frame_time = lx.number("frame time")?;
        // motion capture runs at 1 to 1000 fps; other "frame times" are corrupt headers, and
        // resampling them to 30 fps would multiply the frames past any memory
        if !(MIN_FRAME_TIME_S..=MAX_FRAME_TIME_S).contains(&frame_time) {
            return Err(lx.err(format!("frame time {frame_time} s is not plausible (a BVH clip runs at 1 to 1000 frames per second)")));
        }
        // the pipeline resamples to 30 fps: bound what that allocates before it does
        if frames as f64 * frame_time > MAX_DURATION_S {
            return Err(lx.err(format!("{frames} frames of {frame_time} s last {:.1} hours, more than the {} hours a clip may last", frames as f64 * frame_time / 3600.0, MAX_DURATION_S / 3600.0)));
        }
        let per_frame: usize = joints.iter().map(|j| j.channels.len()).sum();
        let available = lx.tokens.len() - lx.pos;
        // Some exporters count the frames one short (CMU's Boxing_Toes.bvh, as Debian's
        // assimp-testmodels ships it, says 3069 and holds 3070): whole frames beyond the
        // header's count are motion, so they are read, with a warning. Fewer values than the
        // header says, or a partial frame, is a damaged file.
        let (whole_frames, partial_values) =
            (available / per_frame.max(1), available % per_frame.max(1));
        let frames = if per_frame > 0
            && partial_values == 0
            && whole_frames > frames
            && whole_frames <= MAX_FRAMES
        {
            eprintln!("warning: {path}: the header says {frames} frames, the file holds {whole_frames}; reading all of them");
            whole_frames
        } else {
            frames
        };
        if available != frames * per_frame {
            let line = lx.line();
            let got_frames = available as f64 / per_frame.max(1) as f64;
            return Err(Error::Invalid(format!(
                "{path}:{line}: header says {frames} frames of {per_frame} channels ({} values), the file has {available} values ({got_frames:.2} frames)",
                frames * per_frame
            )));
        }
        let mut values = Vec::with_capacity(frames);
        for f in 0..frames {
            let mut row = Vec::with_capacity(per_frame);
            for _ in 0..per_frame {
                row.push(lx.number(&format!("channel value of frame {f}"))?);
            }
            values.push(row);
        }
        Ok(Bvh { joints, frame_time, values })
    }

    /// Writes BVH text. Numbers use Rust's shortest round-trip formatting, so reading the output
    /// gives back exactly the same f64 values (far beyond the 6 significant digits required).
    pub fn to_text(&self) -> String {
        let mut s = String::from("HIERARCHY\n");
        self.write_joint(&mut s, 0, 0);
        let _ =
            writeln!(s, "MOTION\nFrames: {}\nFrame Time: {}", self.values.len(), self.frame_time);
        for row in &self.values {
            let line: Vec<String> = row.iter().map(|v| format!("{v}")).collect();
            s += &line.join(" ");
            s.push('\n');
        }
        s
    }

    fn write_joint(&self, s: &mut String, j: usize, depth: usize) {
        let ind = "\t".repeat(depth);
        let joint = &self.joints[j];
        let kw = if joint.parent.is_none() { "ROOT" } else { "JOINT" };
        let o = joint.offset;
        let _ =
            writeln!(s, "{ind}{kw} {}\n{ind}{{\n{ind}\tOFFSET {} {} {}", joint.name, o.x, o.y, o.z);
        let ch: Vec<&str> = joint.channels.iter().map(|c| c.name()).collect();
        let _ = writeln!(s, "{ind}\tCHANNELS {} {}", ch.len(), ch.join(" "));
        for (c, child) in self.joints.iter().enumerate() {
            if child.parent == Some(j) {
                self.write_joint(s, c, depth + 1);
            }
        }
        if let Some(e) = joint.end_site {
            let _ = writeln!(
                s,
                "{ind}\tEnd Site\n{ind}\t{{\n{ind}\t\tOFFSET {} {} {}\n{ind}\t}}",
                e.x, e.y, e.z
            );
        }
        let _ = writeln!(s, "{ind}}}");
    }

    pub fn write(&self, path: &Path) -> Result<()> {
        check_output_folder(path)?;
        crate::fsio::write_atomic(path, self.to_text().as_bytes())
    }

    /// Per frame and joint: the local rotation and, where the joint has position channels, its
    /// local translation (which replaces the offset, as BVH players do).
    pub fn decode_frame(&self, f: usize) -> (Vec<DQuat>, Vec<Option<DVec3>>) {
        let row = &self.values[f];
        let mut k = 0;
        let mut rots = Vec::with_capacity(self.joints.len());
        let mut trans = Vec::with_capacity(self.joints.len());
        for j in &self.joints {
            let mut q = DQuat::IDENTITY;
            let mut t = DVec3::ZERO;
            let mut has_t = false;
            for c in &j.channels {
                let v = row[k];
                k += 1;
                match c {
                    Channel::Xposition => (t.x, has_t) = (v, true),
                    Channel::Yposition => (t.y, has_t) = (v, true),
                    Channel::Zposition => (t.z, has_t) = (v, true),
                    // BVH rotations compose in channel order: R = R1·R2·R3
                    Channel::Xrotation => q *= DQuat::from_rotation_x(v.to_radians()),
                    Channel::Yrotation => q *= DQuat::from_rotation_y(v.to_radians()),
                    Channel::Zrotation => q *= DQuat::from_rotation_z(v.to_radians()),
                }
            }
            rots.push(q);
            trans.push(has_t.then_some(t));
        }
        (rots, trans)
    }

    /// Encodes local rotations (and translations for joints with position channels) into one
    /// frame of channel values, in each joint's own channel order.
    pub fn encode_frame(joints: &[BvhJoint], rots: &[DQuat], trans: &[DVec3]) -> Vec<f64> {
        let mut row = Vec::new();
        for (j, joint) in joints.iter().enumerate() {
            let euler = joint.euler_order().map(|o| rots[j].to_euler(o));
            let mut r = 0;
            for c in &joint.channels {
                let v = match c {
                    Channel::Xposition => trans[j].x,
                    Channel::Yposition => trans[j].y,
                    Channel::Zposition => trans[j].z,
                    _ => {
                        let (a, b, cc) = euler.unwrap_or((0.0, 0.0, 0.0));
                        r += 1;
                        [a, b, cc][r - 1].to_degrees()
                    }
                };
                row.push(v);
            }
        }
        row
    }
}

fn parse_joint(lx: &mut Lexer, joints: &mut Vec<BvhJoint>, parent: Option<usize>) -> Result<()> {
    let name = lx.next("joint name")?.to_string();
    if name == "{" {
        lx.pos -= 1;
        return Err(lx.err("joint has no name"));
    }
    if joints.len() > 10_000 {
        return Err(lx.err("more than 10000 joints"));
    }
    lx.expect("{")?;
    lx.expect("OFFSET")?;
    let offset = lx.vec3("OFFSET")?;
    let index = joints.len();
    joints.push(BvhJoint { name, parent, offset, channels: Vec::new(), end_site: None });
    lx.expect("CHANNELS")?;
    let n = lx.number("channel count")?;
    if n != 3.0 && n != 6.0 && n != 0.0 {
        return Err(lx.err(format!(
            "joint '{}' has {n} channels; BVH joints have 0, 3 or 6",
            joints[index].name
        )));
    }
    for _ in 0..n as usize {
        let t = lx.next("a channel name")?;
        let c = Channel::parse(t).ok_or_else(|| {
            lx.pos -= 1;
            lx.err(format!(
                "'{}' is not a channel name (joint '{}' declares {n} channels)",
                Lexer::shown(t),
                joints[index].name
            ))
        })?;
        joints[index].channels.push(c);
    }
    let rot = joints[index].channels.iter().filter(|c| c.is_rotation()).count();
    if rot != 0 && joints[index].euler_order().is_none() {
        return Err(lx.err(format!(
            "joint '{}' needs three distinct rotation channels",
            joints[index].name
        )));
    }
    loop {
        let t = lx.next("'JOINT', 'End Site' or '}'")?;
        match t.to_ascii_lowercase().as_str() {
            "joint" => parse_joint(lx, joints, Some(index))?,
            "end" => {
                lx.expect("Site")?;
                lx.expect("{")?;
                lx.expect("OFFSET")?;
                joints[index].end_site = Some(lx.vec3("End Site OFFSET")?);
                lx.expect("}")?;
            }
            "}" => return Ok(()),
            _ => {
                lx.pos -= 1;
                return Err(lx.err(format!(
                    "expected 'JOINT', 'End Site' or '}}', found '{}'",
                    Lexer::shown(t)
                )));
            }
        }
    }
}

/// An error naming the folder when `path`'s folder does not exist: checked before long work
/// whose result goes there, as well as at the write.
pub fn check_output_folder(path: &Path) -> Result<()> {
    match path.parent().filter(|d| !d.as_os_str().is_empty() && !d.is_dir()) {
        Some(dir) => Err(Error::Invalid(format!(
            "cannot write {}: the folder {} does not exist",
            path.display(),
            dir.display()
        ))),
        None => Ok(()),
    }
}
