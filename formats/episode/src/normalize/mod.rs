//! Shared conventions that every converter of scizor-convert normalizes to (here, beside the
//! episode model, so drivers use them as the pipeline does).
//!
//! Source datasets disagree on almost every convention that matters for
//! learning from actions, so conversion goes through one fixed target:
//!
//! * **Quaternions** are stored `x, y, z, w` (scalar last), because that is
//!   how robosuite / robomimic write `robot0_eef_quat` and how scipy's
//!   `Rotation.as_quat` returns them. Constructors for scalar-first data
//!   (`w, x, y, z`, e.g. MuJoCo `qpos`) are explicit
//!   ([`rotation::Quat::from_wxyz`]). Products follow the Hamilton convention,
//!   so `a * b` is the rotation `b` followed by `a`, exactly like the matrix
//!   product `R_a * R_b`.
//! * **Roll-pitch-yaw** is the Open-X-Embodiment convention, which is scipy's
//!   extrinsic `'xyz'`: `R = Rz(yaw) * Ry(pitch) * Rx(roll)`. Pitch lies in
//!   `[-pi/2, pi/2]`, roll and yaw in `[-pi, pi]`; at gimbal lock yaw is set
//!   to zero (as scipy sets the third angle to zero).
//! * **Axis-angle** is a rotation vector `axis * angle` with the angle in
//!   `[0, pi]`, the form robosuite's OSC_POSE controller consumes.
//! * **Actions** are the 7-DoF delta end-effector action of Open-X-Embodiment
//!   and Octo: `[dx, dy, dz, droll, dpitch, dyaw, gripper]`, translation in
//!   metres in the robot base frame, the rotation delta as roll-pitch-yaw of
//!   the base-frame delta rotation, and **gripper 1 = open, 0 = closed**.
//!   robosuite's own gripper command is the opposite sign convention
//!   (-1 = open, +1 = closed), see [`actions`].
//! * **Time** is measured in control steps; the SCIZOR reference compares
//!   2-second windows, so window sizes depend on each dataset's control
//!   frequency, see [`timeline`].
//!
//! Everything that reads raw numbers returns a [`NormalizeError`] instead of
//! panicking: datasets contain NaNs, all-zero quaternions and ragged arrays
//! often enough that a converter must be able to report and skip them.

pub mod actions;
pub mod rotation;
pub mod timeline;

use std::fmt;

/// Result alias for this module; named so it does not shadow `std::result::Result`.
pub type NormalizeResult<T> = Result<T, NormalizeError>;

/// Why a normalization step rejected its input.
#[derive(Debug, Clone, PartialEq)]
pub enum NormalizeError {
    /// A value that must be a real number was NaN or infinite.
    NonFinite { quantity: &'static str },
    /// A quaternion too short to define a rotation (its norm is given).
    DegenerateQuaternion { norm: f64 },
    /// A 3x3 matrix that is not a proper rotation (orthonormal, determinant +1).
    NotARotationMatrix { orthogonality_error: f64, determinant: f64 },
    /// A slice had the wrong number of elements.
    WrongLength { quantity: &'static str, expected: usize, actual: usize },
    /// Two per-step sequences that must be parallel have different lengths.
    LengthMismatch { first: &'static str, first_len: usize, second: &'static str, second_len: usize },
    /// An action with fewer dimensions than the 7 that OSC_POSE + gripper needs.
    ActionTooShort { dims: usize },
    /// Controller limits whose input range is empty, so no scale follows.
    EmptyInputRange { input_min: f64, input_max: f64 },
    /// A flat row-major buffer whose length is not a multiple of its row length.
    RaggedBuffer { quantity: &'static str, len: usize, row_len: usize },
    /// A control frequency that is not finite and positive.
    InvalidFrequency { fps: f64 },
    /// A frequency above 1 GHz, at which nanosecond ticks would collide.
    FrequencyTooHighForNanoseconds { fps: f64 },
    /// A duration that is not finite and positive.
    InvalidDuration { seconds: f64 },
    /// `seconds * fps` does not fit in `usize`.
    StepCountOverflow { seconds: f64, fps: f64 },
    /// The 2 s comparison window has fewer than the 2 steps the reference needs.
    WindowTooShort { fps: f64, steps: usize },
    /// A chunk length of zero steps.
    ZeroChunkSteps,
    /// Frames were requested from a chunk with no steps.
    EmptyChunk,
    /// Timestamps that must be ascending decrease at `index`.
    UnsortedTimestamps { quantity: &'static str, index: usize },
    /// A negative maximum sample age.
    NegativeMaxAge { max_age_ns: i64 },
    /// An error in one step (row) of a longer sequence.
    InStep { step: usize, source: Box<NormalizeError> },
}

impl NormalizeError {
    /// Attaches the step index, so errors from whole-episode conversions say where.
    pub fn in_step(self, step: usize) -> NormalizeError {
        NormalizeError::InStep { step, source: Box::new(self) }
    }
}

impl fmt::Display for NormalizeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NormalizeError::NonFinite { quantity } => {
                write!(f, "{quantity} contains NaN or infinite values")
            }
            NormalizeError::DegenerateQuaternion { norm } => {
                write!(f, "quaternion has norm {norm:e}, too close to zero to define a rotation")
            }
            NormalizeError::NotARotationMatrix { orthogonality_error, determinant } => write!(
                f,
                "matrix is not a rotation: max |R R^T - I| = {orthogonality_error:e}, \
                 det = {determinant}"
            ),
            NormalizeError::WrongLength { quantity, expected, actual } => {
                write!(f, "{quantity} must have {expected} values, got {actual}")
            }
            NormalizeError::LengthMismatch { first, first_len, second, second_len } => {
                write!(f, "{first} has {first_len} steps but {second} has {second_len}; they must match")
            }
            NormalizeError::ActionTooShort { dims } => write!(
                f,
                "action has {dims} dims; robosuite OSC_POSE actions need at least 7 \
                 (dx, dy, dz, ax, ay, az, gripper)"
            ),
            NormalizeError::EmptyInputRange { input_min, input_max } => {
                write!(f, "controller input range [{input_min}, {input_max}] is empty; no scale can be derived")
            }
            NormalizeError::RaggedBuffer { quantity, len, row_len } => {
                write!(f, "{quantity} buffer of {len} values is not a whole number of rows of {row_len}")
            }
            NormalizeError::InvalidFrequency { fps } => {
                write!(f, "control frequency must be finite and > 0 Hz, got {fps} Hz")
            }
            NormalizeError::FrequencyTooHighForNanoseconds { fps } => {
                write!(f, "frequency {fps} Hz is above 1e9 Hz: ticks on a nanosecond grid would collide")
            }
            NormalizeError::InvalidDuration { seconds } => {
                write!(f, "duration must be finite and > 0 s, got {seconds} s")
            }
            NormalizeError::StepCountOverflow { seconds, fps } => {
                write!(f, "{seconds} s at {fps} Hz is more steps than fit in usize")
            }
            NormalizeError::WindowTooShort { fps, steps } => write!(
                f,
                "a 2 s window at {fps} Hz has {steps} step(s); at least 2 are needed \
                 (control frequency must be >= 1 Hz)"
            ),
            NormalizeError::ZeroChunkSteps => write!(f, "chunk length must be at least 1 step"),
            NormalizeError::EmptyChunk => {
                write!(f, "cannot pick frames from an empty chunk (0 steps)")
            }
            NormalizeError::UnsortedTimestamps { quantity, index } => write!(
                f,
                "{quantity} must be sorted ascending, but index {index} is earlier than index {}",
                index.saturating_sub(1)
            ),
            NormalizeError::NegativeMaxAge { max_age_ns } => {
                write!(f, "maximum sample age must be >= 0 ns, got {max_age_ns} ns")
            }
            NormalizeError::InStep { step, source } => write!(f, "step {step}: {source}"),
        }
    }
}

impl std::error::Error for NormalizeError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            NormalizeError::InStep { source, .. } => Some(source.as_ref()),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error;

    #[test]
    fn messages_name_the_offending_values() {
        let too_short = NormalizeError::ActionTooShort { dims: 6 };
        assert!(too_short.to_string().starts_with("action has 6 dims"));

        let window = NormalizeError::WindowTooShort { fps: 0.5, steps: 1 };
        assert!(window.to_string().contains("0.5 Hz"), "{window}");

        let unsorted = NormalizeError::UnsortedTimestamps { quantity: "sample times", index: 3 };
        assert_eq!(unsorted.to_string(), "sample times must be sorted ascending, but index 3 is earlier than index 2");
    }

    #[test]
    fn step_context_wraps_and_exposes_the_cause() {
        let error = NormalizeError::DegenerateQuaternion { norm: 0.0 }.in_step(4);
        assert_eq!(error.to_string(), "step 4: quaternion has norm 0e0, too close to zero to define a rotation");
        let cause = error.source().expect("InStep has a source");
        assert_eq!(cause.to_string(), NormalizeError::DegenerateQuaternion { norm: 0.0 }.to_string());
        assert!(NormalizeError::ZeroChunkSteps.source().is_none());
    }
}
