//! Skeletons and joint roles: the one place that knows how joints are named. Roles are detected
//! from the common conventions (CMU/Xia, Mixamo, 100STYLE, Bandai Namco), a mapping file can
//! override any of them, and a skeleton that cannot be mapped is an error listing what is missing.
use std::collections::HashMap;
use std::path::Path;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    Hips,
    Neck,
    Head,
    LeftHip,
    LeftKnee,
    LeftAnkle,
    LeftToe,
    RightHip,
    RightKnee,
    RightAnkle,
    RightToe,
    LeftShoulder,
    LeftElbow,
    LeftWrist,
    RightShoulder,
    RightElbow,
    RightWrist,
}

pub const ALL_ROLES: [Role; 17] = [
    Role::Hips,
    Role::Neck,
    Role::Head,
    Role::LeftHip,
    Role::LeftKnee,
    Role::LeftAnkle,
    Role::LeftToe,
    Role::RightHip,
    Role::RightKnee,
    Role::RightAnkle,
    Role::RightToe,
    Role::LeftShoulder,
    Role::LeftElbow,
    Role::LeftWrist,
    Role::RightShoulder,
    Role::RightElbow,
    Role::RightWrist,
];

impl Role {
    pub fn name(self) -> String {
        serde_json::to_value(self)
            .ok()
            .and_then(|v| v.as_str().map(String::from))
            .unwrap_or_default()
    }

    /// Base names in order of preference (normalised: lower case, no separators). Order matters:
    /// CMU's "LeftShoulder" is the clavicle and its "LeftArm" the shoulder joint, while 100STYLE's
    /// "LeftShoulder" is the shoulder joint, so "arm" is tried before "shoulder".
    fn bases(self) -> (&'static [&'static str], Option<bool>) {
        use Role::*;
        let left = Some(true);
        let right = Some(false);
        match self {
            Hips => (&["hips", "pelvis", "hip"], None),
            Neck => (&["neck", "neck1"], None),
            Head => (&["head"], None),
            LeftHip | RightHip => {
                (&["upleg", "upperleg", "thigh", "hip"], if self == LeftHip { left } else { right })
            }
            LeftKnee | RightKnee => (
                &["leg", "lowerleg", "shin", "calf", "knee"],
                if self == LeftKnee { left } else { right },
            ),
            LeftAnkle | RightAnkle => {
                (&["foot", "ankle"], if self == LeftAnkle { left } else { right })
            }
            LeftToe | RightToe => {
                (&["toebase", "toes", "toe", "ball"], if self == LeftToe { left } else { right })
            }
            LeftShoulder | RightShoulder => {
                (&["arm", "upperarm", "shoulder"], if self == LeftShoulder { left } else { right })
            }
            LeftElbow | RightElbow => {
                (&["forearm", "lowerarm", "elbow"], if self == LeftElbow { left } else { right })
            }
            LeftWrist | RightWrist => {
                (&["hand", "wrist"], if self == LeftWrist { left } else { right })
            }
        }
    }

    fn mirror(self) -> Role {
        use Role::*;
        match self {
            LeftHip => RightHip,
            RightHip => LeftHip,
            LeftKnee => RightKnee,
            RightKnee => LeftKnee,
            LeftAnkle => RightAnkle,
            RightAnkle => LeftAnkle,
            LeftToe => RightToe,
            RightToe => LeftToe,
            LeftShoulder => RightShoulder,
            RightShoulder => LeftShoulder,
            LeftElbow => RightElbow,
            RightElbow => LeftElbow,
            LeftWrist => RightWrist,
            RightWrist => LeftWrist,
            other => other,
        }
    }
}

/// Lower case with namespace prefixes ("mixamorig:") and separators removed.
fn normalise(name: &str) -> String {
    let n = name.rsplit(':').next().unwrap_or(name);
    n.chars().filter(|c| c.is_alphanumeric()).collect::<String>().to_lowercase()
}

fn candidates(base: &str, left: bool) -> [String; 4] {
    let (long, short) = if left { ("left", "l") } else { ("right", "r") };
    [
        format!("{long}{base}"),
        format!("{short}{base}"),
        format!("{base}{short}"),
        format!("{base}{long}"),
    ]
}

/// The skeleton's topology and rest offsets, with its role map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Skeleton {
    pub names: Vec<String>,
    pub parents: Vec<Option<usize>>,
    /// Rest offset of each joint from its parent, in the skeleton's units.
    pub offsets: Vec<DVec3>,
    pub end_sites: Vec<Option<DVec3>>,
    pub roles: HashMap<Role, usize>,
}

/// A mapping file: JSON object from role name (e.g. "left_ankle") to joint name.
pub type RoleMapping = HashMap<Role, String>;

pub fn read_mapping(path: &Path) -> Result<RoleMapping> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| {
        let roles: Vec<String> = ALL_ROLES.iter().map(|r| r.name()).collect();
        Error::Invalid(format!(
            "{}: not a role mapping ({e}); expected {{\"role\": \"joint name\"}} with roles {}",
            path.display(),
            roles.join(", ")
        ))
    })
}

impl Skeleton {
    /// Builds the skeleton and detects roles; `mapping` entries override detection.
    pub fn new(
        names: Vec<String>,
        parents: Vec<Option<usize>>,
        offsets: Vec<DVec3>,
        end_sites: Vec<Option<DVec3>>,
        mapping: Option<&RoleMapping>,
        source: &str,
    ) -> Result<Skeleton> {
        let norm: Vec<String> = names.iter().map(|n| normalise(n)).collect();
        let mut roles = HashMap::new();
        for role in ALL_ROLES {
            if let Some(joint) = mapping.and_then(|m| m.get(&role)) {
                let j = names.iter().position(|n| n == joint).ok_or_else(|| {
                    Error::Invalid(format!("{source}: the mapping gives joint '{joint}' for {}, but the skeleton has no such joint", role.name()))
                })?;
                roles.insert(role, j);
                continue;
            }
            let (bases, side) = role.bases();
            let found = bases.iter().find_map(|b| match side {
                None => norm.iter().position(|n| n == b),
                Some(left) => {
                    candidates(b, left).iter().find_map(|c| norm.iter().position(|n| n == c))
                }
            });
            if let Some(j) = found {
                roles.insert(role, j);
            }
        }
        let missing: Vec<String> =
            ALL_ROLES.iter().filter(|r| !roles.contains_key(r)).map(|r| r.name()).collect();
        if !missing.is_empty() {
            return Err(Error::Invalid(format!(
                "{source}: cannot map the skeleton: no joint found for {}. Joints are: {}. Give a mapping file (--map) with {{\"role\": \"joint name\"}} entries",
                missing.join(", "),
                names.join(", ")
            )));
        }
        Ok(Skeleton { names, parents, offsets, end_sites, roles })
    }

    pub fn len(&self) -> usize {
        self.names.len()
    }
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }
    /// The topmost joint (the one without a parent).
    pub fn root(&self) -> usize {
        self.parents.iter().position(|p| p.is_none()).unwrap_or(0)
    }
    pub fn role(&self, r: Role) -> usize {
        self.roles[&r]
    }

    /// Each joint's body part, Motion Puzzle's five: 0 left leg, 1 right leg, 2 spine (hips,
    /// back, neck, head and anything unassigned), 3 left arm, 4 right arm. A joint belongs to
    /// the limb whose hip or shoulder role it is, or descends from.
    pub fn body_parts(&self) -> Vec<usize> {
        let limbs = [
            (Role::LeftHip, 0),
            (Role::RightHip, 1),
            (Role::LeftShoulder, 3),
            (Role::RightShoulder, 4),
        ];
        (0..self.len())
            .map(|j| {
                let mut a = Some(j);
                while let Some(k) = a {
                    if let Some(&(_, part)) =
                        limbs.iter().find(|(r, _)| self.roles.get(r) == Some(&k))
                    {
                        return part;
                    }
                    a = self.parents[k];
                }
                2
            })
            .collect()
    }

    /// Tree distance of each joint from the root.
    pub fn depths(&self) -> Vec<usize> {
        (0..self.len())
            .map(|j| {
                let (mut d, mut a) = (0, self.parents[j]);
                while let Some(k) = a {
                    d += 1;
                    a = self.parents[k];
                }
                d
            })
            .collect()
    }

    /// The joints above the hips (their ancestors), nearest first: a root that a rig may hold
    /// still at the origin while the hips carry the motion.
    pub fn above_hips(&self) -> Vec<usize> {
        let mut out = Vec::new();
        let mut a = self.parents[self.role(Role::Hips)];
        while let Some(j) = a {
            out.push(j);
            a = self.parents[j];
        }
        out
    }

    /// The joints from the hips up to the neck, inclusive: the spine chain.
    pub fn spine_chain(&self) -> Vec<usize> {
        let (hips, mut j) = (self.role(Role::Hips), self.role(Role::Neck));
        let mut chain = vec![j];
        while j != hips {
            match self.parents[j] {
                Some(p) => {
                    chain.push(p);
                    j = p;
                }
                None => break,
            }
        }
        chain.reverse();
        chain
    }

    /// Each joint's left/right partner (itself when it has none), from the roles where they
    /// apply and from side tokens in the names elsewhere ("Left"/"Right", "_L"/"_R", "L"/"R").
    pub fn mirror_partners(&self) -> Vec<usize> {
        let mut partner: Vec<usize> = (0..self.len()).collect();
        for (&role, &j) in &self.roles {
            partner[j] = self.roles[&role.mirror()];
        }
        let by_name: HashMap<&str, usize> =
            self.names.iter().enumerate().map(|(i, n)| (n.as_str(), i)).collect();
        for (j, name) in self.names.iter().enumerate() {
            if partner[j] != j || self.roles.values().any(|&r| r == j) {
                continue;
            }
            if let Some(&p) = swap_side(name).iter().find_map(|n| by_name.get(n.as_str())) {
                partner[j] = p;
            }
        }
        partner
    }

    /// Leg length (cm in a converted clip): hip joint to ankle along the bones, the mean of the
    /// two legs. A body measure that does not depend on the rest pose, for inputs that should
    /// not see the actor's size.
    pub fn leg_length(&self) -> f64 {
        let leg = |h: Role, a: Role| self.path_length(self.role(h), self.role(a));
        0.5 * (leg(Role::LeftHip, Role::LeftAnkle) + leg(Role::RightHip, Role::RightAnkle))
    }

    /// Sum of rest bone lengths along the tree path between two joints.
    pub fn path_length(&self, a: usize, b: usize) -> f64 {
        let ancestors = |mut j: usize| {
            let mut v = vec![j];
            while let Some(p) = self.parents[j] {
                v.push(p);
                j = p;
            }
            v
        };
        let (pa, pb) = (ancestors(a), ancestors(b));
        let common = pa.iter().find(|j| pb.contains(j)).copied().unwrap_or(0);
        let up = |path: &[usize]| {
            path.iter()
                .take_while(|&&j| j != common)
                .map(|&j| self.offsets[j].length())
                .sum::<f64>()
        };
        up(&pa) + up(&pb)
    }

    /// Topological order is guaranteed by construction (parents come before children).
    pub fn children(&self, j: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.len()).filter(move |&c| self.parents[c] == Some(j))
    }
}

/// Candidate names of a joint's mirror partner.
fn swap_side(name: &str) -> Vec<String> {
    let mut out = Vec::new();
    for (a, b) in [
        ("Left", "Right"),
        ("Right", "Left"),
        ("left", "right"),
        ("right", "left"),
        ("LEFT", "RIGHT"),
        ("RIGHT", "LEFT"),
    ] {
        if name.contains(a) {
            out.push(name.replacen(a, b, 1));
        }
    }
    for (a, b) in
        [("_L", "_R"), ("_R", "_L"), ("_l", "_r"), ("_r", "_l"), (".L", ".R"), (".R", ".L")]
    {
        if let Some(stem) = name.strip_suffix(a) {
            out.push(format!("{stem}{b}"));
        }
    }
    for (a, b) in [("L_", "R_"), ("R_", "L_"), ("l_", "r_"), ("r_", "l_")] {
        if let Some(stem) = name.strip_prefix(a) {
            out.push(format!("{b}{stem}"));
        }
    }
    // "LHipJoint" / "RHipJoint": a single side letter before an upper-case letter
    let mut cs = name.chars();
    if let (Some(first), Some(second)) = (cs.next(), cs.next()) {
        if second.is_uppercase() && (first == 'L' || first == 'R') {
            out.push(format!("{}{}", if first == 'L' { 'R' } else { 'L' }, &name[1..]));
        }
    }
    out
}
