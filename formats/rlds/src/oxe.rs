//! Open-X-Embodiment dataset profiles and named mixtures, kept as data files.
//!
//! Octo and OpenVLA turn every OXE dataset into one standardized step (cameras, instruction,
//! proprio, a 7-DoF EEF action `[dx, dy, dz, droll, dpitch, dyaw, gripper]` with the gripper
//! absolute, 1 = open, 0 = closed) with one hand-written Python function per dataset
//! (octo-models/octo: `octo/data/oxe/oxe_standardization_transforms.py`). Those transforms are
//! almost all the same few moves: take a feature or some of its columns, pad with constants,
//! convert a quaternion, fix the gripper convention. So here they are data:
//! `profiles/oxe.toml` describes each dataset with a small declarative vocabulary
//! ([`ActionPart`]) and `profiles/mixtures.toml` lists Octo's named mixtures. Adding or fixing a
//! dataset is an edit to a TOML file, reviewable against the Octo source line by line, and the
//! tests below check the files.
//!
//! Both files are compiled in with `include_str!` and parsed once on first use
//! ([`std::sync::OnceLock`]). They are part of the crate, not user input, so a malformed file is a
//! build defect: parsing panics with the reason, and the unit tests parse both files.
//!
//! Where we differ from Octo, on purpose:
//! * We never drop steps (a pruner must keep step indices aligned with the source). Octo's
//!   `relabel_actions` (bridge) drops the last step; we keep it and give it a zero xyz/rot delta.
//!   Octo's temporal subsampling (aloha, berkeley_rpt, gnm) is only recorded
//!   ([`OxeProfile::octo_subsample`]), not applied.
//! * Arithmetic is f64; Octo computes in float32, so values agree to float32 precision only.

use std::sync::OnceLock;

use serde::Deserialize;

use crate::error::RldsError;

const OXE_TOML: &str = include_str!("../profiles/oxe.toml");
const MIXTURES_TOML: &str = include_str!("../profiles/mixtures.toml");

/// Action encodings of Octo's `ActionEncoding` (`octo/data/oxe/oxe_dataset_configs.py`).
const ACTION_ENCODINGS: &[&str] = &["EEF_POS", "JOINT_POS", "JOINT_POS_BIMANUAL", "NAV_2D", "JOINT_POS_BIMANUAL_NAV"];
/// Proprio encodings of Octo's `ProprioEncoding`.
const PROPRIO_ENCODINGS: &[&str] = &["NONE", "POS_EULER", "POS_QUAT", "JOINT", "JOINT_BIMANUAL", "POS_NAV"];

/// Width of the unified action: xyz delta, roll/pitch/yaw delta, absolute gripper.
pub const EEF_WIDTH: usize = 7;

/// How one OXE dataset maps onto Octo's standardized step. Feature keys are RLDS step feature
/// paths without the `steps/` prefix (`"action/world_vector"`); camera and depth keys are names
/// inside `observation`, as in Octo's `image_obs_keys`.
#[derive(Debug, Clone, PartialEq)]
pub struct OxeProfile {
    /// TFDS dataset name, e.g. `fractal20220817_data`.
    pub name: String,
    /// Rate of the stored data in Hz (SCIZOR's `OXE_DATASET_CONTROL_FREQUENCY`); `None` where
    /// that table has none.
    pub control_hz: Option<f64>,
    /// Octo's primary (external) camera.
    pub image_primary: Option<String>,
    /// Octo's secondary (external) camera.
    pub image_secondary: Option<String>,
    /// Octo's wrist camera.
    pub image_wrist: Option<String>,
    /// Depth images paired with the cameras (raw keys, before any Octo renaming).
    pub depth_primary: Option<String>,
    pub depth_secondary: Option<String>,
    pub depth_wrist: Option<String>,
    /// Step feature that holds the instruction.
    pub language_key: Option<String>,
    /// Octo replaces this dataset's instruction with `""` ("uninformative"), so a model trained
    /// through Octo never saw it.
    pub language_blanked: bool,
    /// The instruction is stored as integer Unicode code points padded with NULs
    /// (language_table), not as a string.
    pub language_codepoints: bool,
    /// Octo's `ActionEncoding` name: `EEF_POS`, `JOINT_POS`, `JOINT_POS_BIMANUAL`, `NAV_2D`,
    /// `JOINT_POS_BIMANUAL_NAV`.
    pub action_encoding: String,
    /// Octo's `ProprioEncoding` name (`NONE`, `POS_EULER`, `POS_QUAT`, ...).
    pub proprio_encoding: String,
    /// Octo keeps only every n-th step of this dataset. Recorded, never applied here.
    pub octo_subsample: Option<u32>,
    /// Parts concatenated per step into the 7-DoF EEF action; empty when the dataset has no
    /// EEF form (JOINT_POS, NAV_2D, ...).
    pub action: Vec<ActionPart>,
    /// Whole-vector modifier (bridge): after assembling, dims 0..6 of step t become
    /// `state[t+1, :6] - state[t, :6]` of this feature; the last step gets zeros there.
    pub relabel_from_state: Option<String>,
    /// Parts forming Octo's `proprio`; empty when Octo has none or it is not expressible
    /// (kuka stores it ZLIB-compressed).
    pub proprio: Vec<ActionPart>,
}

/// One piece of a per-step vector. The vocabulary of `profiles/oxe.toml`.
#[derive(Debug, Clone, PartialEq)]
pub enum ActionPart {
    /// Columns of a step feature, optionally transformed.
    Take(Take),
    /// `width` constant columns (`{ zeros = N }`, `{ ones = N }`).
    Const { value: f64, width: usize },
}

/// `{ take = KEY, ... }`: columns of a step feature. Modifiers apply in the order
/// select, `divide`, `rotation`, `gripper`.
#[derive(Debug, Clone, PartialEq)]
pub struct Take {
    /// Step feature path.
    pub key: String,
    /// Which columns.
    pub select: Select,
    /// Divide every selected value by this (mujoco_manip stores the gripper in 0..255).
    pub divide: Option<f64>,
    /// Rotation conversion of the selected columns.
    pub rotation: Option<Rotation>,
    /// Gripper convention fix of the (single) selected column.
    pub gripper: Option<Gripper>,
}

/// Column selection with Python semantics, so entries read like the Octo source
/// (`a[:, -8:-2]` is `start = -8, end = -2`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Select {
    /// Every column.
    All,
    /// `a[start:end]`; negative counts from the end, out-of-range bounds clamp as in Python.
    Range { start: Option<i64>, end: Option<i64> },
    /// `a[i:i+1]`; negative counts from the end; out of range is an error.
    Index(i64),
}

/// Rotation conversions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum Rotation {
    /// Quaternion `(x, y, z, w)` to `(roll, pitch, yaw)`; see [`quat_to_euler`].
    #[serde(rename = "quat_to_euler")]
    QuatToEuler,
}

/// Gripper conventions, mapped to absolute 1 = open, 0 = closed. Octo's helpers are in
/// `octo/data/utils/data_utils.py`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum Gripper {
    /// Already absolute, 1 = open (toto's `open_gripper`, pusht).
    #[serde(rename = "as_is")]
    AsIs,
    /// `clip(a, 0, 1)` (taco_play: -1/1 → 0/1).
    #[serde(rename = "clip")]
    Clip,
    /// `1 - a` (absolute, 1 = closed).
    #[serde(rename = "invert")]
    Invert,
    /// `1 - clip(a, 0, 1)` (robomimic-style -1 = open / +1 = closed).
    #[serde(rename = "invert_clip")]
    InvertClip,
    /// Continuous → 0/1; see [`binarize_gripper`].
    #[serde(rename = "binarize")]
    Binarize,
    /// Relative +1 = close / -1 = open → absolute; see [`rel2abs_gripper`].
    #[serde(rename = "rel2abs")]
    Rel2Abs,
}

/// A named mixture: datasets and their relative sampling weights, in Octo's order.
#[derive(Debug, Clone, PartialEq)]
pub struct Mixture {
    /// Canonical name (aliases resolved).
    pub name: String,
    /// `(dataset, weight)`, duplicates removed keeping the first weight, as Octo does.
    pub weights: Vec<(String, f64)>,
}

// ---------------------------------------------------------------------------------------------
// Lookup
// ---------------------------------------------------------------------------------------------

/// Every profile of `profiles/oxe.toml`, in file order.
pub fn profiles() -> &'static [OxeProfile] {
    static PROFILES: OnceLock<Vec<OxeProfile>> = OnceLock::new();
    PROFILES.get_or_init(|| parse_profiles(OXE_TOML).unwrap_or_else(|e| panic!("profiles/oxe.toml: {e}")))
}

/// The profile of a TFDS dataset name (exact, as Octo looks them up).
pub fn profile(name: &str) -> Option<&'static OxeProfile> {
    profiles().iter().find(|p| p.name == name)
}

fn mixture_defs() -> &'static [MixtureDef] {
    static MIXTURES: OnceLock<Vec<MixtureDef>> = OnceLock::new();
    MIXTURES.get_or_init(|| parse_mixtures(MIXTURES_TOML).unwrap_or_else(|e| panic!("profiles/mixtures.toml: {e}")))
}

/// Canonical mixture names, in file order (aliases not included).
pub fn mixture_names() -> Vec<&'static str> {
    mixture_defs().iter().map(|m| m.name.as_str()).collect()
}

/// A mixture by canonical name or alias, case-insensitive (`"magic_soup"`, `"RT-1"`).
/// `extends` is expanded and later duplicates dropped, so the weights are what Octo's
/// `make_oxe_dataset_kwargs_and_weights` would use.
pub fn mixture(name: &str) -> Option<Mixture> {
    let defs = mixture_defs();
    let def = find_mixture(defs, name)?;
    let mut weights: Vec<(String, f64)> = Vec::new();
    expand_mixture(defs, def, &mut weights, 0);
    Some(Mixture { name: def.name.clone(), weights })
}

fn find_mixture<'a>(defs: &'a [MixtureDef], name: &str) -> Option<&'a MixtureDef> {
    let wanted = name.trim().to_ascii_lowercase();
    defs.iter()
        .find(|m| m.name.to_ascii_lowercase() == wanted || m.aliases.iter().any(|a| a.to_ascii_lowercase() == wanted))
}

fn expand_mixture(defs: &[MixtureDef], def: &MixtureDef, out: &mut Vec<(String, f64)>, depth: usize) {
    // parse_mixtures rejects cycles; the depth bound only guards against a logic error.
    assert!(depth < 16, "mixture `extends` nests too deep at {}", def.name);
    if let Some(base) = &def.extends {
        let base = find_mixture(defs, base).expect("checked by parse_mixtures");
        expand_mixture(defs, base, out, depth + 1);
    }
    for (dataset, weight) in &def.members {
        if !out.iter().any(|(d, _)| d == dataset) {
            out.push((dataset.clone(), *weight));
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Evaluation
// ---------------------------------------------------------------------------------------------

/// A step feature of one episode: row-major f64 values and the per-step width (1 for
/// scalars), as `column` callbacks return it.
pub type Column = (Vec<f64>, usize);

impl OxeProfile {
    /// Whether this dataset has a 7-DoF EEF form, i.e. can join a mixed-dataset action space.
    /// False for JOINT_POS / bimanual / NAV datasets (Octo trains those with other heads).
    pub fn can_unify(&self) -> bool {
        self.action_encoding == "EEF_POS" && !self.action.is_empty()
    }

    /// The unified 7-DoF action of one episode of `len` steps: `len * 7` values, row-major.
    ///
    /// `column(key)` returns a step feature of the episode as row-major f64 values and its
    /// per-step width (1 for scalars, booleans as 0/1), or `None` when the episode lacks it.
    /// The whole episode is needed at once because `binarize`, `rel2abs` and the state relabel
    /// look at neighbouring steps.
    pub fn eef_action(&self, len: usize, column: &dyn Fn(&str) -> Option<Column>) -> Result<Vec<f64>, RldsError> {
        if !self.can_unify() {
            return Err(RldsError::NotUnifiable { dataset: self.name.clone(), encoding: self.action_encoding.clone() });
        }
        let mut cache = Vec::new();
        let (mut out, width) = self.assemble(&self.action, len, column, &mut cache)?;
        if width != EEF_WIDTH {
            return Err(RldsError::ActionWidth { dataset: self.name.clone(), width });
        }
        if let Some(key) = &self.relabel_from_state {
            let (state, sw) = self.fetch(key, len, column, &mut cache)?;
            if sw < 6 {
                return Err(self.misshaped(key, format!("width {sw}, relabel needs at least 6")));
            }
            for t in 0..len {
                for j in 0..6 {
                    out[t * EEF_WIDTH + j] = if t + 1 < len {
                        state[(t + 1) * sw + j] - state[t * sw + j]
                    } else {
                        // Octo drops this step (no successor state); we keep it, motionless.
                        0.0
                    };
                }
            }
        }
        Ok(out)
    }

    /// Octo's `proprio` of one episode as `(values, width)`, row-major; `None` when the profile
    /// has no proprio parts.
    pub fn proprio_values(
        &self,
        len: usize,
        column: &dyn Fn(&str) -> Option<Column>,
    ) -> Result<Option<Column>, RldsError> {
        if self.proprio.is_empty() {
            return Ok(None);
        }
        let mut cache = Vec::new();
        self.assemble(&self.proprio, len, column, &mut cache).map(Some)
    }

    /// Concatenates the parts' per-step blocks into one row-major matrix.
    fn assemble(
        &self,
        parts: &[ActionPart],
        len: usize,
        column: &dyn Fn(&str) -> Option<Column>,
        cache: &mut Vec<(String, Column)>,
    ) -> Result<Column, RldsError> {
        let mut blocks: Vec<Column> = Vec::with_capacity(parts.len());
        for part in parts {
            blocks.push(match part {
                ActionPart::Const { value, width } => (vec![*value; len * width], *width),
                ActionPart::Take(take) => self.take(take, len, column, cache)?,
            });
        }
        let width: usize = blocks.iter().map(|b| b.1).sum();
        let mut out = Vec::with_capacity(len * width);
        for t in 0..len {
            for (values, w) in &blocks {
                out.extend_from_slice(&values[t * w..(t + 1) * w]);
            }
        }
        Ok((out, width))
    }

    fn take(
        &self,
        take: &Take,
        len: usize,
        column: &dyn Fn(&str) -> Option<Column>,
        cache: &mut Vec<(String, Column)>,
    ) -> Result<Column, RldsError> {
        let key = take.key.as_str();
        let (values, width) = self.fetch(key, len, column, cache)?;
        let (lo, hi) = match take.select {
            Select::All => (0, width),
            Select::Range { start, end } => {
                let lo = py_bound(start, width, 0);
                let hi = py_bound(end, width, width);
                (lo, hi.max(lo))
            }
            Select::Index(i) => {
                let j = if i < 0 { i + width as i64 } else { i };
                if j < 0 || j >= width as i64 {
                    return Err(self.misshaped(key, format!("index {i} out of width {width}")));
                }
                (j as usize, j as usize + 1)
            }
        };
        let mut w = hi - lo;
        let mut block = Vec::with_capacity(len * w);
        for t in 0..len {
            block.extend_from_slice(&values[t * width + lo..t * width + hi]);
        }
        if let Some(d) = take.divide {
            block.iter_mut().for_each(|x| *x /= d);
        }
        if let Some(Rotation::QuatToEuler) = take.rotation {
            if w != 4 {
                return Err(self.misshaped(key, format!("quat_to_euler on {w} columns, needs 4")));
            }
            block = block.chunks_exact(4).flat_map(|q| quat_to_euler([q[0], q[1], q[2], q[3]])).collect();
            w = 3;
        }
        if let Some(g) = take.gripper {
            if w != 1 {
                return Err(self.misshaped(key, format!("gripper on {w} columns, needs 1")));
            }
            block = apply_gripper(g, &block);
        }
        Ok((block, w))
    }

    /// Fetches a column once per evaluation and checks it holds `len * width` values.
    fn fetch(
        &self,
        key: &str,
        len: usize,
        column: &dyn Fn(&str) -> Option<Column>,
        cache: &mut Vec<(String, Column)>,
    ) -> Result<Column, RldsError> {
        if let Some((_, c)) = cache.iter().find(|(k, _)| k == key) {
            return Ok(c.clone());
        }
        let (values, width) =
            column(key).ok_or_else(|| RldsError::MissingKey { dataset: self.name.clone(), key: key.to_string() })?;
        if values.len() != len * width {
            return Err(self.misshaped(key, format!("{} values for {len} steps of width {width}", values.len())));
        }
        cache.push((key.to_string(), (values.clone(), width)));
        Ok((values, width))
    }

    fn misshaped(&self, key: &str, detail: String) -> RldsError {
        RldsError::Misshaped { dataset: self.name.clone(), key: key.to_string(), detail }
    }
}

/// A Python slice bound: negative counts from the end, then clamp to `0..=width`.
fn py_bound(b: Option<i64>, width: usize, default: usize) -> usize {
    match b {
        None => default,
        Some(b) => {
            let b = if b < 0 { b + width as i64 } else { b };
            b.clamp(0, width as i64) as usize
        }
    }
}

fn apply_gripper(g: Gripper, a: &[f64]) -> Vec<f64> {
    match g {
        Gripper::AsIs => a.to_vec(),
        Gripper::Clip => a.iter().map(|x| x.clamp(0.0, 1.0)).collect(),
        Gripper::Invert => a.iter().map(|x| 1.0 - x).collect(),
        Gripper::InvertClip => a.iter().map(|x| 1.0 - x.clamp(0.0, 1.0)).collect(),
        Gripper::Binarize => binarize_gripper(a),
        Gripper::Rel2Abs => rel2abs_gripper(a),
    }
}

// ---------------------------------------------------------------------------------------------
// Gripper and rotation helpers (semantics of octo/data/utils/data_utils.py and
// tensorflow_graphics euler.from_quaternion, reimplemented)
// ---------------------------------------------------------------------------------------------

/// Continuous gripper (1 = open) to 0/1, as Octo's `binarize_gripper_actions`.
///
/// `> 0.95` is open (1), `< 0.05` is closed (0); an intermediate value takes the value of the
/// next non-intermediate step after it (a reverse scan), since the gripper is moving towards
/// that state. A run of intermediates at the very end has no later state; like Octo we then
/// give up and copy the episode's last raw value into that run (so the output is not binary
/// there). We keep Octo's choice so our actions match what Octo-trained models saw.
pub fn binarize_gripper(a: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len()];
    let Some(&last) = a.last() else { return out };
    let mut carry = last;
    for i in (0..a.len()).rev() {
        if a[i] > 0.95 {
            carry = 1.0;
        } else if a[i] < 0.05 {
            carry = 0.0;
        }
        out[i] = carry;
    }
    out
}

/// Relative gripper actions (+1 = close, -1 = open, ~0 = no change) to absolute 0/1
/// (1 = open), as Octo's `rel2abs_gripper_actions`.
///
/// `a > 0.1` closes, `a < -0.1` opens, anything else keeps the previous state. The state before
/// the first command is the opposite of that command (a first "close" means it was open);
/// an episode with no command at all is open throughout.
pub fn rel2abs_gripper(a: &[f64]) -> Vec<f64> {
    // +1 = opening, -1 = closing, 0 = no change (Octo's thresholded_actions)
    let cmd: Vec<i8> = a
        .iter()
        .map(|&x| {
            if x < -0.1 {
                1
            } else if x > 0.1 {
                -1
            } else {
                0
            }
        })
        .collect();
    let first = cmd.iter().copied().find(|&c| c != 0).unwrap_or(0);
    let mut state: i8 = if first == 0 { 1 } else { -first };
    cmd.iter()
        .map(|&c| {
            if c != 0 {
                state = c;
            }
            if state > 0 {
                1.0
            } else {
                0.0
            }
        })
        .collect()
}

/// Quaternion `(x, y, z, w)` (the order tensorflow_graphics and so Octo use) to Euler angles
/// `(roll, pitch, yaw)` about x, y, z, extrinsic XYZ: the rotation is `Rz(yaw) Ry(pitch)
/// Rx(roll)`, as `tfg.geometry.transformation.euler.from_quaternion`.
///
/// Like tfg the quaternion is not renormalized, matrix entries are clipped to [-1, 1], and near
/// gimbal lock (`| |r20| - 1 | < 1e-6`) yaw is set to 0 and the rotation put into roll. tfg
/// nudges some denominators away from zero by a small epsilon; we do the same with an f64-sized
/// one, which only matters when both atan2 arguments are zero.
pub fn quat_to_euler(q: [f64; 4]) -> [f64; 3] {
    let [x, y, z, w] = q;
    let c = |v: f64| v.clamp(-1.0, 1.0);
    let r00 = c(1.0 - 2.0 * (y * y + z * z));
    let r10 = c(2.0 * (x * y + w * z));
    let r21 = c(2.0 * (y * z + w * x));
    let r22 = c(1.0 - 2.0 * (x * x + y * y));
    let r20 = c(2.0 * (x * z - w * y));
    let r01 = c(2.0 * (x * y - w * z));
    let r02 = c(2.0 * (x * z + w * y));
    let eps = 10.0 * f64::EPSILON;
    let nonzero_sign = |v: f64| if v >= 0.0 { 1.0 } else { -1.0 };
    if (r20.abs() - 1.0).abs() < 1e-6 {
        let s = nonzero_sign(r20);
        let r02 = r02 + nonzero_sign(r02) * eps;
        [(-s * r01).atan2(-s * r02), -s * std::f64::consts::FRAC_PI_2, 0.0]
    } else {
        let pitch = -r20.asin();
        let s = nonzero_sign(pitch.cos());
        let r00 = r00 + nonzero_sign(r00) * eps;
        let r22 = r22 + nonzero_sign(r22) * eps;
        [(r21 * s).atan2(r22 * s), pitch, (r10 * s).atan2(r00 * s)]
    }
}

// ---------------------------------------------------------------------------------------------
// Parsing and validation
// ---------------------------------------------------------------------------------------------

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ProfilesFile {
    dataset: Vec<RawProfile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawProfile {
    name: String,
    control_hz: Option<f64>,
    image_primary: Option<String>,
    image_secondary: Option<String>,
    image_wrist: Option<String>,
    depth_primary: Option<String>,
    depth_secondary: Option<String>,
    depth_wrist: Option<String>,
    language_key: Option<String>,
    #[serde(default)]
    language_blanked: bool,
    #[serde(default)]
    language_codepoints: bool,
    action_encoding: String,
    proprio_encoding: String,
    octo_subsample: Option<u32>,
    action: Vec<RawPart>,
    relabel_from_state: Option<String>,
    #[serde(default)]
    proprio: Vec<RawPart>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPart {
    take: Option<String>,
    start: Option<i64>,
    end: Option<i64>,
    index: Option<i64>,
    divide: Option<f64>,
    rotation: Option<Rotation>,
    gripper: Option<Gripper>,
    zeros: Option<usize>,
    ones: Option<usize>,
}

impl RawPart {
    fn into_part(self) -> Result<ActionPart, String> {
        let take_fields = self.start.is_some()
            || self.end.is_some()
            || self.index.is_some()
            || self.divide.is_some()
            || self.rotation.is_some()
            || self.gripper.is_some();
        match (self.take, self.zeros, self.ones) {
            (Some(key), None, None) => {
                if key.is_empty() || key.starts_with("steps/") || key.starts_with('/') {
                    return Err(format!("take = {key:?}: a step feature path without `steps/`"));
                }
                let select = match (self.index, self.start, self.end) {
                    (Some(_), Some(_), _) | (Some(_), _, Some(_)) => {
                        return Err(format!("{key}: `index` excludes `start`/`end`"))
                    }
                    (Some(i), None, None) => Select::Index(i),
                    (None, None, None) => Select::All,
                    (None, start, end) => Select::Range { start, end },
                };
                if self.rotation.is_some() && self.gripper.is_some() {
                    return Err(format!("{key}: `rotation` and `gripper` on one part"));
                }
                if matches!(self.divide, Some(d) if d == 0.0 || !d.is_finite()) {
                    return Err(format!("{key}: `divide` must be finite and non-zero"));
                }
                Ok(ActionPart::Take(Take {
                    key,
                    select,
                    divide: self.divide,
                    rotation: self.rotation,
                    gripper: self.gripper,
                }))
            }
            (None, Some(n), None) | (None, None, Some(n)) if !take_fields => {
                if n == 0 {
                    return Err("a constant part needs a width of at least 1".into());
                }
                let value = if self.ones.is_some() { 1.0 } else { 0.0 };
                Ok(ActionPart::Const { value, width: n })
            }
            _ => Err("a part is exactly one of `take`, `zeros`, `ones` \
                      (modifiers only on `take`)"
                .into()),
        }
    }
}

fn parse_profiles(text: &str) -> Result<Vec<OxeProfile>, String> {
    let file: ProfilesFile = toml::from_str(text).map_err(|e| e.to_string())?;
    let mut out: Vec<OxeProfile> = Vec::with_capacity(file.dataset.len());
    for raw in file.dataset {
        let name = raw.name;
        let ctx = |e: String| format!("dataset {name}: {e}");
        if out.iter().any(|p| p.name == name) {
            return Err(ctx("listed twice".into()));
        }
        if !ACTION_ENCODINGS.contains(&raw.action_encoding.as_str()) {
            return Err(ctx(format!("unknown action_encoding {:?}", raw.action_encoding)));
        }
        if !PROPRIO_ENCODINGS.contains(&raw.proprio_encoding.as_str()) {
            return Err(ctx(format!("unknown proprio_encoding {:?}", raw.proprio_encoding)));
        }
        if matches!(raw.control_hz, Some(hz) if !(hz > 0.0 && hz.is_finite())) {
            return Err(ctx("control_hz must be positive".into()));
        }
        if raw.octo_subsample == Some(0) {
            return Err(ctx("octo_subsample must be at least 1".into()));
        }
        if raw.action_encoding != "EEF_POS" && !raw.action.is_empty() {
            return Err(ctx("action parts describe the 7-DoF EEF action; use [] here".into()));
        }
        if raw.relabel_from_state.is_some() && raw.action.is_empty() {
            return Err(ctx("relabel_from_state without action parts".into()));
        }
        if (raw.language_blanked || raw.language_codepoints) && raw.language_key.is_none() {
            return Err(ctx("language flags without language_key".into()));
        }
        let action = raw.action.into_iter().map(RawPart::into_part).collect::<Result<Vec<_>, _>>().map_err(ctx)?;
        let proprio = raw.proprio.into_iter().map(RawPart::into_part).collect::<Result<Vec<_>, _>>().map_err(ctx)?;
        if proprio.iter().any(|p| matches!(p, ActionPart::Take(t) if t.gripper.is_some())) {
            return Err(ctx("gripper modifiers belong to the action, not proprio".into()));
        }
        out.push(OxeProfile {
            name,
            control_hz: raw.control_hz,
            image_primary: raw.image_primary,
            image_secondary: raw.image_secondary,
            image_wrist: raw.image_wrist,
            depth_primary: raw.depth_primary,
            depth_secondary: raw.depth_secondary,
            depth_wrist: raw.depth_wrist,
            language_key: raw.language_key,
            language_blanked: raw.language_blanked,
            language_codepoints: raw.language_codepoints,
            action_encoding: raw.action_encoding,
            proprio_encoding: raw.proprio_encoding,
            octo_subsample: raw.octo_subsample,
            action,
            relabel_from_state: raw.relabel_from_state,
            proprio,
        });
    }
    Ok(out)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MixturesFile {
    mixture: Vec<MixtureDef>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MixtureDef {
    name: String,
    #[serde(default)]
    aliases: Vec<String>,
    extends: Option<String>,
    members: Vec<(String, f64)>,
}

fn parse_mixtures(text: &str) -> Result<Vec<MixtureDef>, String> {
    let file: MixturesFile = toml::from_str(text).map_err(|e| e.to_string())?;
    let defs = file.mixture;
    let mut seen: Vec<String> = Vec::new();
    for m in &defs {
        for n in std::iter::once(&m.name).chain(&m.aliases) {
            let n = n.to_ascii_lowercase();
            if seen.contains(&n) {
                return Err(format!("mixture name or alias {n:?} used twice"));
            }
            seen.push(n);
        }
        if let Some((d, w)) = m.members.iter().find(|(_, w)| !(*w > 0.0 && w.is_finite())) {
            return Err(format!("mixture {}: weight {w} of {d} must be positive", m.name));
        }
    }
    for m in &defs {
        // follow `extends` to the end; a chain longer than the number of mixtures is a cycle
        let mut cur = m;
        for step in 0.. {
            let Some(base) = &cur.extends else { break };
            if step >= defs.len() {
                return Err(format!("mixture {}: `extends` cycle", m.name));
            }
            cur = find_mixture(&defs, base).ok_or_else(|| format!("mixture {}: extends unknown {base:?}", cur.name))?;
        }
    }
    Ok(defs)
}

// ---------------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

    /// Octo's OXE_MAGIC_SOUP members (reference format-rlds.md section 10).
    const MAGIC_SOUP: [&str; 25] = [
        "fractal20220817_data",
        "kuka",
        "bridge_dataset",
        "taco_play",
        "jaco_play",
        "berkeley_cable_routing",
        "roboturk",
        "nyu_door_opening_surprising_effectiveness",
        "viola",
        "berkeley_autolab_ur5",
        "toto",
        "language_table",
        "stanford_hydra_dataset_converted_externally_to_rlds",
        "austin_buds_dataset_converted_externally_to_rlds",
        "nyu_franka_play_dataset_converted_externally_to_rlds",
        "furniture_bench_dataset_converted_externally_to_rlds",
        "ucsd_kitchen_dataset_converted_externally_to_rlds",
        "austin_sailor_dataset_converted_externally_to_rlds",
        "austin_sirius_dataset_converted_externally_to_rlds",
        "bc_z",
        "dlr_edan_shared_control_converted_externally_to_rlds",
        "iamlab_cmu_pickup_insert_converted_externally_to_rlds",
        "utaustin_mutex",
        "berkeley_fanuc_manipulation",
        "cmu_stretch",
    ];

    /// Builds a `column` closure over a fixed map.
    fn columns(cols: Vec<(&str, Vec<f64>, usize)>) -> impl Fn(&str) -> Option<(Vec<f64>, usize)> {
        let map: HashMap<String, (Vec<f64>, usize)> =
            cols.into_iter().map(|(k, v, w)| (k.to_string(), (v, w))).collect();
        move |k: &str| map.get(k).cloned()
    }

    fn assert_close(got: &[f64], want: &[f64]) {
        assert_eq!(got.len(), want.len(), "got {got:?}, want {want:?}");
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!((g - w).abs() < 1e-9, "element {i}: got {g}, want {w} ({got:?})");
        }
    }

    #[test]
    fn oxe_files_parse_and_cover_the_reference_table() {
        let ps = profiles();
        // The reference table (section 9) has Octo's 58 configs: 51 EEF_POS, 3 JOINT_POS,
        // 2 JOINT_POS_BIMANUAL, 1 NAV_2D, 1 JOINT_POS_BIMANUAL_NAV.
        assert_eq!(ps.len(), 58);
        let count = |e: &str| ps.iter().filter(|p| p.action_encoding == e).count();
        assert_eq!(count("EEF_POS"), 51);
        assert_eq!(count("JOINT_POS"), 3);
        assert_eq!(count("JOINT_POS_BIMANUAL"), 2);
        assert_eq!(count("NAV_2D"), 1);
        assert_eq!(count("JOINT_POS_BIMANUAL_NAV"), 1);
        // every EEF_POS dataset has parts, every other has none
        for p in ps {
            assert_eq!(p.can_unify(), p.action_encoding == "EEF_POS", "{}", p.name);
        }
        assert!(!mixture_names().is_empty());
    }

    #[test]
    fn oxe_every_magic_soup_member_has_a_unifiable_profile() {
        for name in MAGIC_SOUP {
            let p = profile(name).unwrap_or_else(|| panic!("no profile for {name}"));
            assert!(p.can_unify(), "{name} cannot be unified");
            assert!(p.image_primary.is_some() || p.image_wrist.is_some(), "{name} has no camera");
            assert!(p.language_key.is_some(), "{name} has no language key");
        }
        let soup: Vec<String> = mixture("oxe_magic_soup").unwrap().weights.into_iter().map(|(d, _)| d).collect();
        assert_eq!(soup, MAGIC_SOUP);
    }

    #[test]
    fn oxe_profile_fields_from_octo() {
        let f = profile("fractal20220817_data").unwrap();
        assert_eq!(f.control_hz, Some(3.0));
        assert_eq!(f.image_primary.as_deref(), Some("image"));
        assert_eq!(f.language_key.as_deref(), Some("observation/natural_language_instruction"));
        assert!(!f.language_blanked);
        let k = profile("kuka").unwrap();
        assert!(k.language_blanked);
        let t = profile("taco_play").unwrap();
        assert_eq!(t.depth_wrist.as_deref(), Some("depth_gripper"));
        let lt = profile("language_table").unwrap();
        assert!(lt.language_codepoints);
        assert_eq!(profile("asu_table_top_converted_externally_to_rlds").unwrap().control_hz, Some(12.5));
        assert_eq!(profile("stanford_mask_vit_converted_externally_to_rlds").unwrap().control_hz, None);
        assert_eq!(profile("aloha_static_dataset").unwrap().octo_subsample, Some(5));
        assert!(profile("not_a_dataset").is_none());
    }

    #[test]
    fn oxe_every_mixture_member_resolves_to_a_profile() {
        let names = mixture_names();
        for n in ["bridge", "rt1", "rtx", "rtx_franka", "oxe_magic_soup", "oxe_flex_act_soup"] {
            assert!(names.contains(&n), "missing mixture {n}");
        }
        for n in names {
            let m = mixture(n).unwrap();
            assert_eq!(m.name, n);
            assert!(!m.weights.is_empty());
            for (d, w) in &m.weights {
                assert!(profile(d).is_some(), "{n}: {d} has no profile");
                assert!(*w > 0.0);
            }
        }
    }

    #[test]
    fn oxe_mixture_aliases() {
        assert_eq!(mixture("magic_soup").unwrap().name, "oxe_magic_soup");
        assert_eq!(mixture("rt-x").unwrap().name, "rtx");
        assert_eq!(mixture("RT-1").unwrap().name, "rt1");
        assert_eq!(mixture("rt1").unwrap().weights, vec![("fractal20220817_data".to_string(), 1.0)]);
        assert_eq!(mixture("bridge").unwrap().weights, vec![("bridge_dataset".to_string(), 1.0)]);
        assert!(mixture("soup").is_none());
    }

    #[test]
    fn oxe_magic_soup_weights_sum() {
        // From the reference table: 0.54087122203 + 0.8341046294 + 29 (integer weights)
        // + 0.1 (language_table) + 0.1 (furniture_bench) + 0.2 (bc_z).
        let m = mixture("oxe_magic_soup").unwrap();
        assert_eq!(m.weights.len(), 25);
        let sum: f64 = m.weights.iter().map(|(_, w)| w).sum();
        assert!((sum - 30.77497585143).abs() < 1e-9, "sum {sum}");
        let w = |d: &str| m.weights.iter().find(|(n, _)| n == d).unwrap().1;
        assert_eq!(w("fractal20220817_data"), 0.54087122203);
        assert_eq!(w("nyu_franka_play_dataset_converted_externally_to_rlds"), 3.0);
    }

    #[test]
    fn oxe_rtx_franka_keeps_first_duplicate_like_octo() {
        let m = mixture("rtx_franka").unwrap();
        // 11 RT-X datasets + 18 Franka entries of which 4 repeat RT-X ones
        assert_eq!(m.weights.len(), 25);
        let w = |d: &str| m.weights.iter().find(|(n, _)| n == d).unwrap().1;
        assert_eq!(w("taco_play"), 2.0);
        assert_eq!(w("berkeley_cable_routing"), 3.0);
        assert_eq!(w("cmu_franka_exploration_dataset_converted_externally_to_rlds"), 5.0);
        assert_eq!(m.weights[0].0, "fractal20220817_data");
        let flex = mixture("oxe_flex_act_soup").unwrap();
        assert_eq!(flex.weights.len(), 32);
        assert!(!profile("aloha_mobile_dataset").unwrap().can_unify());
    }

    #[test]
    fn oxe_binarize_by_hand() {
        // reverse scan: 1.0 -> 1; 0.3 takes 1; 0.97 -> 1; 0.5 takes 1; 0.02 -> 0; 0.0 -> 0;
        // 0.5 takes 0; 1.0 -> 1
        assert_close(
            &binarize_gripper(&[1.0, 0.5, 0.0, 0.02, 0.5, 0.97, 0.3, 1.0]),
            &[1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0],
        );
        // thresholds are strict: 0.95 and 0.05 are intermediate and take the next decided
        // value (0.96 -> 1), so only the final 0.04 is closed
        assert_close(&binarize_gripper(&[0.95, 0.05, 0.96, 0.04]), &[1.0, 1.0, 1.0, 0.0]);
        // trailing intermediates take the last raw value (Octo's carry starts at actions[-1])
        assert_close(&binarize_gripper(&[0.0, 0.6, 0.7]), &[0.0, 0.7, 0.7]);
        assert!(binarize_gripper(&[]).is_empty());
    }

    #[test]
    fn oxe_rel2abs_by_hand() {
        // close at 2, open at 5: open before the first close
        assert_close(&rel2abs_gripper(&[0.0, 0.0, 1.0, 0.0, 0.0, -1.0, 0.0]), &[1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0]);
        // first command is "open": closed before it
        assert_close(&rel2abs_gripper(&[0.0, 0.0, -1.0, 0.0]), &[0.0, 0.0, 1.0, 1.0]);
        // |a| <= 0.1 is no command; 0.5 closes
        assert_close(&rel2abs_gripper(&[0.05, -0.1, 0.5, 0.1]), &[1.0, 1.0, 0.0, 0.0]);
        // no grasp at all: open throughout
        assert_close(&rel2abs_gripper(&[0.0, 0.05, -0.1]), &[1.0, 1.0, 1.0]);
        assert!(rel2abs_gripper(&[]).is_empty());
    }

    #[test]
    fn oxe_simple_gripper_ops() {
        let a = [-1.0, 0.25, 2.0];
        assert_close(&apply_gripper(Gripper::Clip, &a), &[0.0, 0.25, 1.0]);
        assert_close(&apply_gripper(Gripper::Invert, &a), &[2.0, 0.75, -1.0]);
        assert_close(&apply_gripper(Gripper::InvertClip, &a), &[1.0, 0.75, 0.0]);
        assert_close(&apply_gripper(Gripper::AsIs, &a), &a);
    }

    #[test]
    fn oxe_bridge_relabel_on_tiny_state() {
        let p = profile("bridge_dataset").unwrap();
        let state = vec![
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 9.0, //
            1.0, 2.0, 3.0, 0.1, 0.2, 0.3, 9.0, //
            1.5, 2.0, 2.0, 0.1, 0.2, 0.5, 9.0,
        ];
        // raw xyz/rot are ignored by the relabel; gripper 1.0, 0.5, 0.0 binarizes to 1, 0, 0
        let action = vec![
            7.0, 7.0, 7.0, 7.0, 7.0, 7.0, 1.0, //
            7.0, 7.0, 7.0, 7.0, 7.0, 7.0, 0.5, //
            7.0, 7.0, 7.0, 7.0, 7.0, 7.0, 0.0,
        ];
        let col = columns(vec![("observation/state", state, 7), ("action", action, 7)]);
        let got = p.eef_action(3, &col).unwrap();
        assert_close(
            &got,
            &[
                1.0, 2.0, 3.0, 0.1, 0.2, 0.3, 1.0, //
                0.5, 0.0, -1.0, 0.0, 0.0, 0.2, 0.0, //
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, // last step: zero delta (Octo drops it)
            ],
        );
    }

    #[test]
    fn oxe_fractal_dict_action() {
        let p = profile("fractal20220817_data").unwrap();
        let col = columns(vec![
            ("action/world_vector", vec![0.1, 0.2, 0.3, -0.1, -0.2, -0.3], 3),
            ("action/rotation_delta", vec![0.01, 0.02, 0.03, 0.04, 0.05, 0.06], 3),
            ("action/gripper_closedness_action", vec![0.0, 1.0], 1),
        ]);
        let got = p.eef_action(2, &col).unwrap();
        assert_close(
            &got,
            &[
                0.1, 0.2, 0.3, 0.01, 0.02, 0.03, 1.0, // open before the first close
                -0.1, -0.2, -0.3, 0.04, 0.05, 0.06, 0.0, // closed
            ],
        );
        // proprio: base_pose_tool_reached (7) + gripper_closed (1)
        let col = columns(vec![
            ("observation/base_pose_tool_reached", (0..14).map(f64::from).collect(), 7),
            ("observation/gripper_closed", vec![0.0, 1.0], 1),
        ]);
        let (v, w) = p.proprio_values(2, &col).unwrap().unwrap();
        assert_eq!(w, 8);
        assert_close(&v[7..9], &[0.0, 7.0]);
    }

    #[test]
    fn oxe_slices_constants_and_state_gripper() {
        // nyu_franka_play: a[-8:-2] + clip(a[-2]) on a 15-wide action
        let p = profile("nyu_franka_play_dataset_converted_externally_to_rlds").unwrap();
        let mut a: Vec<f64> = (0..15).map(f64::from).collect();
        a[13] = -1.0;
        let got = p.eef_action(1, &columns(vec![("action", a, 15)])).unwrap();
        assert_close(&got, &[7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 0.0]);

        // language_table: 2-D action, 4 zeros, gripper always open
        let p = profile("language_table").unwrap();
        let got = p.eef_action(1, &columns(vec![("action", vec![0.3, -0.4], 2)])).unwrap();
        assert_close(&got, &[0.3, -0.4, 0.0, 0.0, 0.0, 0.0, 1.0]);

        // berkeley_fanuc: 6-wide action, gripper = 1 - state[6]
        let p = profile("berkeley_fanuc_manipulation").unwrap();
        let state = vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 5.0];
        let col = columns(vec![("action", vec![1.0; 6], 6), ("observation/state", state, 8)]);
        assert_close(&p.eef_action(1, &col).unwrap(), &[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0]);

        // cmu_stretch: a[:-1]
        let p = profile("cmu_stretch").unwrap();
        let a: Vec<f64> = (0..8).map(f64::from).collect();
        let got = p.eef_action(1, &columns(vec![("action", a, 8)])).unwrap();
        assert_close(&got, &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);

        // toto: bool open_gripper passes through
        let p = profile("toto").unwrap();
        let col = columns(vec![
            ("action/world_vector", vec![0.0; 3], 3),
            ("action/rotation_delta", vec![0.0; 3], 3),
            ("action/open_gripper", vec![1.0], 1),
        ]);
        assert_close(&p.eef_action(1, &col).unwrap(), &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn oxe_quaternion_action() {
        // iamlab: xyz + euler(quat a[3:7]) + a[7]; quaternion is a 90 degree turn about z
        let p = profile("iamlab_cmu_pickup_insert_converted_externally_to_rlds").unwrap();
        let s = FRAC_PI_4.sin();
        let a = vec![0.1, 0.2, 0.3, 0.0, 0.0, s, s, 1.0];
        let got = p.eef_action(1, &columns(vec![("action", a, 8)])).unwrap();
        assert_close(&got, &[0.1, 0.2, 0.3, 0.0, 0.0, FRAC_PI_2, 1.0]);
    }

    /// Hamilton product of (x, y, z, w) quaternions.
    fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
        let [ax, ay, az, aw] = a;
        let [bx, by, bz, bw] = b;
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    }

    #[test]
    fn oxe_quat_to_euler_known_rotations() {
        assert_close(&quat_to_euler([0.0, 0.0, 0.0, 1.0]), &[0.0, 0.0, 0.0]);
        let h = 0.15_f64; // half of 0.3 rad
        assert_close(&quat_to_euler([h.sin(), 0.0, 0.0, h.cos()]), &[0.3, 0.0, 0.0]);
        assert_close(&quat_to_euler([0.0, h.sin(), 0.0, h.cos()]), &[0.0, 0.3, 0.0]);
        assert_close(&quat_to_euler([0.0, 0.0, h.sin(), h.cos()]), &[0.0, 0.0, 0.3]);
        // extrinsic XYZ: q = qz(yaw) * qy(pitch) * qx(roll)
        let (r, pch, y) = (0.1_f64, -0.2_f64, 0.3_f64);
        let qx = [(r / 2.0).sin(), 0.0, 0.0, (r / 2.0).cos()];
        let qy = [0.0, (pch / 2.0).sin(), 0.0, (pch / 2.0).cos()];
        let qz = [0.0, 0.0, (y / 2.0).sin(), (y / 2.0).cos()];
        assert_close(&quat_to_euler(qmul(qz, qmul(qy, qx))), &[r, pch, y]);
        // the other composition order is a different rotation
        let wrong = quat_to_euler(qmul(qx, qmul(qy, qz)));
        assert!((wrong[0] - r).abs() > 1e-3 || (wrong[2] - y).abs() > 1e-3);
        // gimbal lock: pitch +90 degrees; yaw folded into roll, yaw = 0
        let s = FRAC_PI_4.sin();
        assert_close(&quat_to_euler([0.0, s, 0.0, s]), &[0.0, FRAC_PI_2, 0.0]);
        let g = quat_to_euler(qmul([0.0, s, 0.0, s], [(0.2_f64).sin(), 0.0, 0.0, (0.2_f64).cos()]));
        assert_close(&g, &[0.4, FRAC_PI_2, 0.0]);
    }

    #[test]
    fn oxe_errors_name_dataset_and_key() {
        let p = profile("fractal20220817_data").unwrap();
        let col = columns(vec![("action/world_vector", vec![0.0; 3], 3)]);
        let e = p.eef_action(1, &col).unwrap_err();
        assert_eq!(
            e,
            RldsError::MissingKey { dataset: "fractal20220817_data".into(), key: "action/rotation_delta".into() }
        );
        assert!(e.to_string().contains("fractal20220817_data"));
        assert!(e.to_string().contains("action/rotation_delta"));

        // wrong number of values for len * width
        let col = columns(vec![
            ("action/world_vector", vec![0.0; 5], 3),
            ("action/rotation_delta", vec![0.0; 3], 3),
            ("action/gripper_closedness_action", vec![0.0], 1),
        ]);
        match p.eef_action(1, &col).unwrap_err() {
            RldsError::Misshaped { dataset, key, .. } => {
                assert_eq!(dataset, "fractal20220817_data");
                assert_eq!(key, "action/world_vector");
            }
            e => panic!("unexpected {e}"),
        }

        // an "as stored" action of the wrong width
        let p = profile("maniskill_dataset_converted_externally_to_rlds").unwrap();
        let e = p.eef_action(1, &columns(vec![("action", vec![0.0; 6], 6)])).unwrap_err();
        assert!(matches!(e, RldsError::ActionWidth { width: 6, .. }), "{e}");

        // index out of range
        let p = profile("iamlab_cmu_pickup_insert_converted_externally_to_rlds").unwrap();
        let e = p.eef_action(1, &columns(vec![("action", vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], 7)]));
        assert!(matches!(e, Err(RldsError::Misshaped { .. })), "{e:?}");

        // JOINT_POS datasets refuse
        let p = profile("berkeley_mvp_converted_externally_to_rlds").unwrap();
        let e = p.eef_action(1, &columns(vec![])).unwrap_err();
        assert!(matches!(e, RldsError::NotUnifiable { .. }));
    }

    #[test]
    fn oxe_parser_rejects_bad_profiles() {
        let base = "[[dataset]]\nname = \"x\"\naction_encoding = \"EEF_POS\"\nproprio_encoding = \"NONE\"\n";
        assert!(parse_profiles(&format!("{base}action = [{{ take = \"action\" }}]\n")).is_ok());
        for bad in [
            "action = [{ take = \"action\", gripper = \"rel2_abs\" }]\n",
            "action = [{ take = \"action\", index = 0, start = 1 }]\n",
            "action = [{ zeros = 3, gripper = \"invert\" }]\n",
            "action = [{ take = \"action\", zeros = 3 }]\n",
            "action = [{ take = \"steps/action\" }]\n",
            "action = [{ take = \"action\", slice = [0, 6] }]\n",
            "action = [{ zeros = 0 }]\n",
            "action = []\ncolour = 1\n",
        ] {
            assert!(parse_profiles(&format!("{base}{bad}")).is_err(), "accepted: {bad}");
        }
        let joint = base.replace("EEF_POS", "JOINT_POS");
        assert!(parse_profiles(&format!("{joint}action = [{{ take = \"action\" }}]\n")).is_err());
        let twice = format!("{base}action = []\n{base}action = []\n");
        assert!(parse_profiles(&twice).is_err());
    }

    #[test]
    fn oxe_parser_rejects_bad_mixtures() {
        let cycle = "[[mixture]]\nname = \"a\"\nextends = \"b\"\nmembers = []\n\
                     [[mixture]]\nname = \"b\"\nextends = \"a\"\nmembers = []\n";
        assert!(parse_mixtures(cycle).is_err());
        let dup = "[[mixture]]\nname = \"a\"\nmembers = []\n\
                   [[mixture]]\nname = \"b\"\naliases = [\"A\"]\nmembers = []\n";
        assert!(parse_mixtures(dup).is_err());
        let zero = "[[mixture]]\nname = \"a\"\nmembers = [[\"bridge_dataset\", 0.0]]\n";
        assert!(parse_mixtures(zero).is_err());
        let unknown = "[[mixture]]\nname = \"a\"\nextends = \"z\"\nmembers = []\n";
        assert!(parse_mixtures(unknown).is_err());
    }
}
