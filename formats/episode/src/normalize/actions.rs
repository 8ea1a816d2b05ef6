//! Conversion of source actions into the Open-X-Embodiment / Octo 7-DoF delta
//! end-effector action `[dx, dy, dz, droll, dpitch, dyaw, gripper]`.
//!
//! Translation is in metres in the robot base frame, the rotation delta is the
//! roll-pitch-yaw (extrinsic `'xyz'`) of the delta rotation, and the gripper is
//! 1 = open, 0 = closed. Two sources are supported: robosuite OSC_POSE delta
//! commands as stored by robomimic, and absolute end-effector pose streams
//! that have to be differenced.

use super::rotation::{base_frame_delta, body_frame_delta, Quat, RotMatrix};
use super::{NormalizeError, NormalizeResult};

/// `[dx, dy, dz, droll, dpitch, dyaw, gripper]`, gripper 1 = open.
pub type DeltaAction = [f64; 7];

/// Dimensions of a [`DeltaAction`], and the minimum for an OSC_POSE action
/// (6 arm dims + 1 gripper dim).
pub const DELTA_ACTION_DIMS: usize = 7;

/// Metres and radians per unit of normalized OSC_POSE input.
///
/// robosuite maps the controller input range linearly onto the output range,
/// `scale = |output_max - output_min| / |input_max - input_min|`; its default
/// `osc_pose.json` has input `[-1, 1]` and output `[-0.05, 0.05]` m for
/// position and `[-0.5, 0.5]` rad for the axis-angle components, giving
/// 0.05 and 0.5. Only symmetric ranges (the robosuite default) are modelled:
/// there the offset terms of robosuite's `scale_action` are zero.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OscPoseScale {
    /// Metres per unit input, applied to `a[0..3]`.
    pub position: f64,
    /// Radians per unit input, applied to the axis-angle `a[3..6]`.
    pub rotation: f64,
}

impl OscPoseScale {
    /// robosuite's default `osc_pose.json` (`output_max = [0.05] * 3 + [0.5] * 3`).
    pub const ROBOSUITE_DEFAULT: OscPoseScale = OscPoseScale { position: 0.05, rotation: 0.5 };

    /// The scale robosuite derives from a controller config's limits, for
    /// datasets recorded with a non-default `output_max` / `output_min`.
    pub fn scale_from_limits(input_min: f64, input_max: f64, output_min: f64, output_max: f64) -> NormalizeResult<f64> {
        if ![input_min, input_max, output_min, output_max].iter().all(|v| v.is_finite()) {
            return Err(NormalizeError::NonFinite { quantity: "OSC_POSE controller limits" });
        }
        let input_span = (input_max - input_min).abs();
        if input_span == 0.0 {
            return Err(NormalizeError::EmptyInputRange { input_min, input_max });
        }
        Ok((output_max - output_min).abs() / input_span)
    }
}

impl Default for OscPoseScale {
    fn default() -> Self {
        OscPoseScale::ROBOSUITE_DEFAULT
    }
}

/// How robosuite OSC_POSE actions are interpreted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OscPoseOptions {
    pub scale: OscPoseScale,
    /// Clip `a[0..6]` to `[-1, 1]` before scaling, as robosuite's controller
    /// does (`np.clip(action, input_min, input_max)`), so the converted action
    /// is the motion the simulator actually commanded. On by default; turn it
    /// off to see the raw (policy-emitted) magnitudes.
    pub clip_inputs: bool,
}

impl Default for OscPoseOptions {
    fn default() -> Self {
        OscPoseOptions { scale: OscPoseScale::ROBOSUITE_DEFAULT, clip_inputs: true }
    }
}

/// How a source dataset encodes its per-step gripper value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GripperConvention {
    /// Already 1 = open, 0 = closed (Open-X-Embodiment); copied unchanged.
    #[default]
    OpenIsOne,
    /// robosuite's gripper command: -1 = open, +1 = closed.
    RobosuiteSign,
    /// 1 = closed, 0 = open (e.g. "gripper closedness" actions).
    ClosedIsOne,
}

impl GripperConvention {
    /// Converts one value to 1 = open, 0 = closed; NaN/infinite is an error.
    pub fn to_open_is_one(self, value: f64) -> NormalizeResult<f64> {
        match self {
            GripperConvention::OpenIsOne => check_gripper(value),
            GripperConvention::RobosuiteSign => open_is_one_from_robosuite_sign(value),
            GripperConvention::ClosedIsOne => open_is_one_from_closed_is_one(value),
        }
    }
}

fn check_gripper(value: f64) -> NormalizeResult<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(NormalizeError::NonFinite { quantity: "gripper value" })
    }
}

/// robosuite `-1 = open, +1 = closed` to `1 = open, 0 = closed`: `(1 - g) / 2`,
/// clipped to `[0, 1]` because robosuite clips the gripper command to
/// `[-1, 1]` before using it.
pub fn open_is_one_from_robosuite_sign(value: f64) -> NormalizeResult<f64> {
    Ok(((1.0 - check_gripper(value)?) / 2.0).clamp(0.0, 1.0))
}

/// The inverse of [`open_is_one_from_robosuite_sign`], for writing actions
/// back out to robosuite: `1 - 2 g`, clipped to `[-1, 1]`.
pub fn robosuite_sign_from_open_is_one(value: f64) -> NormalizeResult<f64> {
    Ok((1.0 - 2.0 * check_gripper(value)?).clamp(-1.0, 1.0))
}

/// `1 = closed` to `1 = open`: `1 - g`. Not clipped, so that out-of-range
/// source values (continuous gripper widths, sensor noise) stay visible.
pub fn open_is_one_from_closed_is_one(value: f64) -> NormalizeResult<f64> {
    Ok(1.0 - check_gripper(value)?)
}

/// Converts one robosuite OSC_POSE delta action (as stored in robomimic
/// `actions`) to a [`DeltaAction`].
///
/// `a[0..3]` is the position delta and `a[3..6]` the axis-angle delta, both
/// normalized to `[-1, 1]`; `a[6]` is the gripper (-1 = open, +1 = closed).
/// Any further dimensions are ignored (8-D robosuite actions carry
/// `base_mode` at index 7). The scaled axis-angle is turned into the
/// roll-pitch-yaw of that rotation rather than copied, because Open-X
/// consumers read `a[3..6]` as Euler angles; for small deltas the two differ
/// only at second order, but not for the large ones.
pub fn oxe_action_from_osc_pose(action: &[f64], options: &OscPoseOptions) -> NormalizeResult<DeltaAction> {
    if action.len() < DELTA_ACTION_DIMS {
        return Err(NormalizeError::ActionTooShort { dims: action.len() });
    }
    let used = &action[..DELTA_ACTION_DIMS];
    if !used.iter().all(|value| value.is_finite()) {
        return Err(NormalizeError::NonFinite { quantity: "OSC_POSE action" });
    }
    let input = |index: usize| {
        if options.clip_inputs {
            used[index].clamp(-1.0, 1.0)
        } else {
            used[index]
        }
    };
    let position_scale = options.scale.position;
    let rotation_scale = options.scale.rotation;
    let axis_angle = [input(3) * rotation_scale, input(4) * rotation_scale, input(5) * rotation_scale];
    let [droll, dpitch, dyaw] = RotMatrix::from_rotvec(axis_angle)?.to_rpy();
    Ok([
        input(0) * position_scale,
        input(1) * position_scale,
        input(2) * position_scale,
        droll,
        dpitch,
        dyaw,
        open_is_one_from_robosuite_sign(used[6])?,
    ])
}

/// [`oxe_action_from_osc_pose`] over a row-major `(N, action_dims)` buffer,
/// e.g. a robomimic `data/demo_k/actions` dataset read as flat `f64`.
/// Errors from a row name the row.
pub fn oxe_actions_from_osc_pose_buffer(
    actions: &[f64],
    action_dims: usize,
    options: &OscPoseOptions,
) -> NormalizeResult<Vec<DeltaAction>> {
    if action_dims < DELTA_ACTION_DIMS {
        return Err(NormalizeError::ActionTooShort { dims: action_dims });
    }
    if actions.len() % action_dims != 0 {
        return Err(NormalizeError::RaggedBuffer { quantity: "action", len: actions.len(), row_len: action_dims });
    }
    actions
        .chunks_exact(action_dims)
        .enumerate()
        .map(|(step, row)| oxe_action_from_osc_pose(row, options).map_err(|error| error.in_step(step)))
        .collect()
}

/// One absolute end-effector pose in the robot base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EefPose {
    pub position: [f64; 3],
    pub orientation: Quat,
}

/// Which side the delta rotation multiplies on when differencing poses.
///
/// Only the rotation is affected; the translation delta is always
/// `p[t+1] - p[t]` in the base frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RotationDeltaFrame {
    /// `dR = R[t+1] * R[t]^T`: the delta is expressed in the base frame,
    /// matching robosuite OSC with `input_ref_frame = "base"`, which applies
    /// `goal = dR @ R`. The Open-X default.
    #[default]
    Base,
    /// `dR = R[t]^T * R[t+1]`: the delta is expressed in the current tool
    /// frame. Offered because the composition order has not been verified for
    /// every dataset; compare both against recorded actions when unsure.
    Body,
}

/// How absolute poses are differenced into actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PoseDeltaOptions {
    pub rotation_frame: RotationDeltaFrame,
    pub gripper: GripperConvention,
}

/// Differences a pose stream into one [`DeltaAction`] per step.
///
/// Action `t` moves from pose `t` to pose `t + 1`: `dpos = p[t+1] - p[t]`,
/// the rotation per [`RotationDeltaFrame`] converted to roll-pitch-yaw, and
/// the gripper is the converted value at `t + 1`, because the gripper state
/// observed at `t + 1` is the result of the command issued at `t`. The last
/// step has no successor: its motion is zero and its gripper is the value at
/// the last step (hold still, keep the gripper as it is), so the output has
/// as many actions as there are poses.
///
/// Quaternions are compared as rotations, so a sign flip `q -> -q` between
/// steps (common in recorded data) is a zero rotation, and every delta is the
/// short rotation (at most pi), e.g. yaw 170 deg -> -170 deg is +20 deg.
/// Quaternions are re-normalized; zero or NaN ones are errors naming the step.
pub fn oxe_actions_from_poses(
    poses: &[EefPose],
    gripper: &[f64],
    options: &PoseDeltaOptions,
) -> NormalizeResult<Vec<DeltaAction>> {
    if poses.len() != gripper.len() {
        return Err(NormalizeError::LengthMismatch {
            first: "poses",
            first_len: poses.len(),
            second: "gripper values",
            second_len: gripper.len(),
        });
    }
    let mut orientations = Vec::with_capacity(poses.len());
    let mut open_is_one = Vec::with_capacity(poses.len());
    for (step, (pose, gripper_value)) in poses.iter().zip(gripper).enumerate() {
        let (orientation, gripper_open) =
            validate_pose(pose, *gripper_value, options.gripper).map_err(|error| error.in_step(step))?;
        orientations.push(orientation);
        open_is_one.push(gripper_open);
    }

    let mut actions = Vec::with_capacity(poses.len());
    for step in 0..poses.len() {
        let next = step + 1;
        if next == poses.len() {
            actions.push([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, open_is_one[step]]);
            continue;
        }
        let (from, to) = (orientations[step], orientations[next]);
        let delta = match options.rotation_frame {
            RotationDeltaFrame::Base => base_frame_delta(from, to),
            RotationDeltaFrame::Body => body_frame_delta(from, to),
        };
        let [droll, dpitch, dyaw] = delta.to_rpy();
        let (p, q) = (poses[step].position, poses[next].position);
        actions.push([q[0] - p[0], q[1] - p[1], q[2] - p[2], droll, dpitch, dyaw, open_is_one[next]]);
    }
    Ok(actions)
}

/// The unit orientation and converted gripper value of one step.
fn validate_pose(pose: &EefPose, gripper_value: f64, convention: GripperConvention) -> NormalizeResult<(Quat, f64)> {
    if !pose.position.iter().all(|value| value.is_finite()) {
        return Err(NormalizeError::NonFinite { quantity: "end-effector position" });
    }
    Ok((pose.orientation.normalized()?, convention.to_open_is_one(gripper_value)?))
}

/// [`oxe_actions_from_poses`] over flat row-major dataset arrays: positions
/// `(N, 3)`, quaternions `(N, 4)` in `x, y, z, w` order (robomimic
/// `robot0_eef_pos` / `robot0_eef_quat`) and one gripper value per step.
pub fn oxe_actions_from_pose_buffers(
    positions: &[f64],
    quaternions_xyzw: &[f64],
    gripper: &[f64],
    options: &PoseDeltaOptions,
) -> NormalizeResult<Vec<DeltaAction>> {
    if positions.len() % 3 != 0 {
        return Err(NormalizeError::RaggedBuffer { quantity: "position", len: positions.len(), row_len: 3 });
    }
    if quaternions_xyzw.len() % 4 != 0 {
        return Err(NormalizeError::RaggedBuffer { quantity: "quaternion", len: quaternions_xyzw.len(), row_len: 4 });
    }
    let steps = positions.len() / 3;
    if quaternions_xyzw.len() / 4 != steps {
        return Err(NormalizeError::LengthMismatch {
            first: "positions",
            first_len: steps,
            second: "quaternions",
            second_len: quaternions_xyzw.len() / 4,
        });
    }
    let poses: Vec<EefPose> = positions
        .chunks_exact(3)
        .zip(quaternions_xyzw.chunks_exact(4))
        .map(|(position, xyzw)| EefPose {
            position: [position[0], position[1], position[2]],
            // Unnormalized on purpose: oxe_actions_from_poses validates and
            // reports the step of a bad quaternion.
            orientation: Quat { x: xyzw[0], y: xyzw[1], z: xyzw[2], w: xyzw[3] },
        })
        .collect();
    oxe_actions_from_poses(&poses, gripper, options)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_close(actual: &[f64], expected: &[f64], tolerance: f64) {
        assert_eq!(actual.len(), expected.len());
        for (index, (a, e)) in actual.iter().zip(expected).enumerate() {
            assert!(
                (a - e).abs() <= tolerance,
                "component {index}: {a} vs {e}; actual {actual:?}, expected {expected:?}"
            );
        }
    }

    fn yaw_pose(position: [f64; 3], yaw_degrees: f64) -> EefPose {
        EefPose { position, orientation: Quat::from_rpy([0.0, 0.0, yaw_degrees.to_radians()]).unwrap() }
    }

    #[test]
    fn gripper_conventions() {
        assert_eq!(open_is_one_from_robosuite_sign(-1.0), Ok(1.0));
        assert_eq!(open_is_one_from_robosuite_sign(1.0), Ok(0.0));
        assert_eq!(open_is_one_from_robosuite_sign(0.0), Ok(0.5));
        assert_eq!(open_is_one_from_robosuite_sign(-0.5), Ok(0.75));
        assert_eq!(open_is_one_from_robosuite_sign(3.0), Ok(0.0));
        assert_eq!(open_is_one_from_robosuite_sign(-3.0), Ok(1.0));
        assert_eq!(robosuite_sign_from_open_is_one(1.0), Ok(-1.0));
        assert_eq!(robosuite_sign_from_open_is_one(0.0), Ok(1.0));
        assert_eq!(robosuite_sign_from_open_is_one(0.75), Ok(-0.5));
        assert_eq!(open_is_one_from_closed_is_one(1.0), Ok(0.0));
        assert_eq!(open_is_one_from_closed_is_one(0.25), Ok(0.75));
        assert_eq!(GripperConvention::OpenIsOne.to_open_is_one(0.3), Ok(0.3));
        assert_eq!(GripperConvention::RobosuiteSign.to_open_is_one(1.0), Ok(0.0));
        assert_eq!(GripperConvention::ClosedIsOne.to_open_is_one(0.0), Ok(1.0));
        for convention in
            [GripperConvention::OpenIsOne, GripperConvention::RobosuiteSign, GripperConvention::ClosedIsOne]
        {
            assert_eq!(
                convention.to_open_is_one(f64::NAN),
                Err(NormalizeError::NonFinite { quantity: "gripper value" })
            );
        }
    }

    #[test]
    fn osc_pose_scales_and_flips_the_gripper() {
        let options = OscPoseOptions::default();
        let action = oxe_action_from_osc_pose(&[1.0, -0.5, 0.2, 0.0, 0.0, 1.0, -1.0], &options).unwrap();
        assert_close(&action, &[0.05, -0.025, 0.01, 0.0, 0.0, 0.5, 1.0], 1e-15);

        let roll_only = oxe_action_from_osc_pose(&[0.0, 0.0, 0.0, -0.4, 0.0, 0.0, 1.0], &options).unwrap();
        assert_close(&roll_only, &[0.0, 0.0, 0.0, -0.2, 0.0, 0.0, 0.0], 1e-15);

        let pitch_only = oxe_action_from_osc_pose(&[0.0, 0.0, 0.0, 0.0, 0.6, 0.0, 0.0], &options).unwrap();
        assert_close(&pitch_only, &[0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.5], 1e-15);
    }

    #[test]
    fn osc_pose_combined_axis_angle_becomes_rpy_of_that_rotation() {
        let options = OscPoseOptions::default();
        let action = oxe_action_from_osc_pose(&[0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0], &options).unwrap();
        // Rotation vector (0.5, 0.5, 0): angle t = 0.5 sqrt(2) about (1,1,0)/sqrt(2).
        // Rodrigues by hand: with c = cos t, s = sin t,
        // r20 = -s/sqrt(2), r21 = s/sqrt(2), r22 = c, r00 = (1 + c)/2, r10 = (1 - c)/2.
        let t = 0.5 * 2.0_f64.sqrt();
        let (s, c) = t.sin_cos();
        let roll = (s / 2.0_f64.sqrt()).atan2(c);
        let pitch = (s / 2.0_f64.sqrt()).atan2(((1.0 + c) / 2.0).hypot((1.0 - c) / 2.0));
        let yaw = ((1.0 - c) / 2.0).atan2((1.0 + c) / 2.0);
        assert_close(&action[3..6], &[roll, pitch, yaw], 1e-14);
        // Evaluated: (0.5435, 0.4773, 0.1354), not the axis-angle (0.5, 0.5, 0) copied over.
        assert_close(
            &action[3..6],
            &[0.543_524_079_557_588_3, 0.477_277_569_169_178_1, 0.135_372_688_468_644_95],
            1e-14,
        );
    }

    #[test]
    fn osc_pose_clipping_is_optional() {
        let raw = [2.0, -3.0, 0.5, 4.0, 0.0, 0.0, -5.0];
        let clipped = oxe_action_from_osc_pose(&raw, &OscPoseOptions::default()).unwrap();
        assert_close(&clipped, &[0.05, -0.05, 0.025, 0.5, 0.0, 0.0, 1.0], 1e-15);

        let unclipped_options = OscPoseOptions { clip_inputs: false, ..OscPoseOptions::default() };
        let unclipped = oxe_action_from_osc_pose(&raw, &unclipped_options).unwrap();
        // Roll of 2 rad (4 * 0.5); the gripper result is still clipped to [0, 1].
        assert_close(&unclipped, &[0.1, -0.15, 0.025, 2.0, 0.0, 0.0, 1.0], 1e-15);

        let custom = OscPoseOptions {
            scale: OscPoseScale {
                position: OscPoseScale::scale_from_limits(-1.0, 1.0, -0.1, 0.1).unwrap(),
                rotation: 0.25,
            },
            clip_inputs: true,
        };
        let scaled = oxe_action_from_osc_pose(&[1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 1.0], &custom).unwrap();
        assert_close(&scaled, &[0.1, 0.0, 0.0, 0.0, 0.0, -0.25, 0.0], 1e-15);
        assert_eq!(OscPoseScale::scale_from_limits(-1.0, 1.0, -0.05, 0.05), Ok(0.05));
        assert_eq!(
            OscPoseScale::scale_from_limits(1.0, 1.0, -0.05, 0.05),
            Err(NormalizeError::EmptyInputRange { input_min: 1.0, input_max: 1.0 })
        );
    }

    #[test]
    fn osc_pose_shape_and_value_errors() {
        let options = OscPoseOptions::default();
        let short = oxe_action_from_osc_pose(&[0.0; 6], &options).unwrap_err();
        assert_eq!(short, NormalizeError::ActionTooShort { dims: 6 });
        assert!(short.to_string().contains("6 dims"));
        assert!(matches!(
            oxe_action_from_osc_pose(&[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0], &options),
            Err(NormalizeError::NonFinite { .. })
        ));
        // base_mode at index 7 is ignored, even when it is garbage.
        let eight = oxe_action_from_osc_pose(&[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, f64::NAN], &options).unwrap();
        assert_close(&eight, &[0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0], 1e-15);
    }

    #[test]
    fn osc_pose_buffer_converts_rows_and_names_bad_ones() {
        let options = OscPoseOptions::default();
        let buffer = [
            1.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, //
            0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0,
        ];
        let actions = oxe_actions_from_osc_pose_buffer(&buffer, 8, &options).unwrap();
        assert_eq!(actions.len(), 2);
        assert_close(&actions[0], &[0.05, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], 1e-15);
        assert_close(&actions[1], &[0.0, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0], 1e-15);
        assert_eq!(oxe_actions_from_osc_pose_buffer(&[], 7, &options), Ok(vec![]));
        assert_eq!(
            oxe_actions_from_osc_pose_buffer(&buffer, 6, &options),
            Err(NormalizeError::ActionTooShort { dims: 6 })
        );
        assert_eq!(
            oxe_actions_from_osc_pose_buffer(&buffer, 7, &options),
            Err(NormalizeError::RaggedBuffer { quantity: "action", len: 16, row_len: 7 })
        );
        let mut bad = buffer;
        bad[9] = f64::INFINITY;
        let error = oxe_actions_from_osc_pose_buffer(&bad, 8, &options).unwrap_err();
        assert_eq!(error, NormalizeError::NonFinite { quantity: "OSC_POSE action" }.in_step(1));
    }

    /// Deterministic small deltas, integrated into poses and recovered.
    fn integrate(deltas: &[[f64; 6]], frame: RotationDeltaFrame) -> Vec<EefPose> {
        let mut position = [0.4, -0.1, 0.9];
        let mut orientation = Quat::from_rpy([3.0, 0.2, -1.0]).unwrap();
        let mut poses = vec![EefPose { position, orientation }];
        for delta in deltas {
            for axis in 0..3 {
                position[axis] += delta[axis];
            }
            let step = Quat::from_rpy([delta[3], delta[4], delta[5]]).unwrap();
            orientation = match frame {
                RotationDeltaFrame::Base => step * orientation,
                RotationDeltaFrame::Body => orientation * step,
            };
            poses.push(EefPose { position, orientation });
        }
        poses
    }

    fn known_deltas() -> Vec<[f64; 6]> {
        (0..50)
            .map(|i| {
                let t = i as f64;
                [
                    0.01 * (0.3 * t).sin(),
                    -0.02 * (0.2 * t).cos(),
                    0.005 * t / 50.0,
                    0.1 * (0.5 * t).sin(),
                    -0.2 * (0.1 * t).cos(),
                    0.3 * (0.7 * t).sin(),
                ]
            })
            .collect()
    }

    #[test]
    fn integrated_deltas_are_recovered_in_both_frames() {
        let deltas = known_deltas();
        for frame in [RotationDeltaFrame::Base, RotationDeltaFrame::Body] {
            let poses = integrate(&deltas, frame);
            let gripper: Vec<f64> = (0..poses.len()).map(|i| if i % 10 < 5 { -1.0 } else { 1.0 }).collect();
            let options = PoseDeltaOptions { rotation_frame: frame, gripper: GripperConvention::RobosuiteSign };
            let actions = oxe_actions_from_poses(&poses, &gripper, &options).unwrap();
            assert_eq!(actions.len(), poses.len());
            for (step, delta) in deltas.iter().enumerate() {
                assert_close(&actions[step][..6], delta, 1e-12);
                let expected_gripper = if (step + 1) % 10 < 5 { 1.0 } else { 0.0 };
                assert_eq!(actions[step][6], expected_gripper, "gripper at step {step}");
            }
            let last = actions.last().unwrap();
            assert_eq!(last, &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        }
        // Using the wrong frame must not recover the deltas (the test can fail).
        let poses = integrate(&deltas, RotationDeltaFrame::Body);
        let actions = oxe_actions_from_poses(&poses, &vec![0.0; poses.len()], &PoseDeltaOptions::default()).unwrap();
        let worst = (0..deltas.len())
            .flat_map(|step| (3..6).map(move |axis| (step, axis)))
            .map(|(step, axis)| (actions[step][axis] - deltas[step][axis]).abs())
            .fold(0.0, f64::max);
        assert!(worst > 1e-3, "base-frame differencing of body-frame poses matched: {worst}");
    }

    #[test]
    fn buffers_give_the_same_actions_as_poses() {
        let poses = integrate(&known_deltas()[..5], RotationDeltaFrame::Base);
        let positions: Vec<f64> = poses.iter().flat_map(|pose| pose.position).collect();
        let quaternions: Vec<f64> = poses.iter().flat_map(|pose| pose.orientation.to_xyzw()).collect();
        let gripper = vec![0.2; poses.len()];
        let options = PoseDeltaOptions { gripper: GripperConvention::ClosedIsOne, ..Default::default() };
        let from_buffers = oxe_actions_from_pose_buffers(&positions, &quaternions, &gripper, &options).unwrap();
        assert_eq!(from_buffers, oxe_actions_from_poses(&poses, &gripper, &options).unwrap());
        assert!(from_buffers.iter().all(|action| (action[6] - 0.8).abs() < 1e-15));

        assert_eq!(
            oxe_actions_from_pose_buffers(&positions[..7], &quaternions, &gripper, &options),
            Err(NormalizeError::RaggedBuffer { quantity: "position", len: 7, row_len: 3 })
        );
        assert_eq!(
            oxe_actions_from_pose_buffers(&positions, &quaternions[..23], &gripper, &options),
            Err(NormalizeError::RaggedBuffer { quantity: "quaternion", len: 23, row_len: 4 })
        );
        assert_eq!(
            oxe_actions_from_pose_buffers(&positions, &quaternions[..20], &gripper, &options),
            Err(NormalizeError::LengthMismatch {
                first: "positions",
                first_len: 6,
                second: "quaternions",
                second_len: 5
            })
        );
        assert_eq!(
            oxe_actions_from_pose_buffers(&positions, &quaternions, &gripper[..5], &options),
            Err(NormalizeError::LengthMismatch {
                first: "poses",
                first_len: 6,
                second: "gripper values",
                second_len: 5
            })
        );
        assert_eq!(oxe_actions_from_pose_buffers(&[], &[], &[], &options), Ok(vec![]));
    }

    #[test]
    fn large_yaw_steps_take_the_short_rotation() {
        let options = PoseDeltaOptions::default();
        let poses = [
            yaw_pose([0.0; 3], 0.0),
            yaw_pose([0.0; 3], 170.0),
            yaw_pose([0.0; 3], -170.0), // crosses +-180: +20 deg, not -340 deg
            yaw_pose([0.0; 3], 175.0),  // back across: -15 deg
            yaw_pose([0.0; 3], -15.0),  // -190 deg the long way is +170 deg the short way
        ];
        let actions = oxe_actions_from_poses(&poses, &[1.0; 5], &options).unwrap();
        let dyaw_degrees: Vec<f64> = actions.iter().map(|action| action[5].to_degrees()).collect();
        assert_close(&dyaw_degrees, &[170.0, 20.0, -15.0, 170.0, 0.0], 1e-9);
        for action in &actions {
            assert_close(&action[3..5], &[0.0, 0.0], 1e-12);
        }
        // The body frame agrees for pure yaw (rotations about one axis commute).
        let body = PoseDeltaOptions { rotation_frame: RotationDeltaFrame::Body, ..options };
        assert_eq!(oxe_actions_from_poses(&poses, &[1.0; 5], &body).unwrap().len(), 5);
        let body_yaw: Vec<f64> =
            oxe_actions_from_poses(&poses, &[1.0; 5], &body).unwrap().iter().map(|a| a[5].to_degrees()).collect();
        assert_close(&body_yaw, &[170.0, 20.0, -15.0, 170.0, 0.0], 1e-9);
    }

    #[test]
    fn last_step_holds_still_with_its_own_gripper() {
        let poses = [yaw_pose([0.0, 0.0, 0.0], 0.0), yaw_pose([0.1, 0.2, 0.3], 10.0)];
        let actions = oxe_actions_from_poses(&poses, &[0.0, 1.0], &PoseDeltaOptions::default()).unwrap();
        assert_close(&actions[0], &[0.1, 0.2, 0.3, 0.0, 0.0, 10f64.to_radians(), 1.0], 1e-15);
        assert_eq!(actions[1], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);

        let single = oxe_actions_from_poses(&poses[..1], &[0.25], &PoseDeltaOptions::default()).unwrap();
        assert_eq!(single, vec![[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.25]]);
        assert_eq!(oxe_actions_from_poses(&[], &[], &PoseDeltaOptions::default()), Ok(vec![]));
    }

    #[test]
    fn quaternion_sign_flips_are_no_rotation() {
        let q = Quat::from_rpy([0.4, -0.3, 2.0]).unwrap();
        let flipped = Quat { x: -q.x, y: -q.y, z: -q.z, w: -q.w };
        let unnormalized = Quat { x: 3.0 * q.x, y: 3.0 * q.y, z: 3.0 * q.z, w: 3.0 * q.w };
        let poses = [
            EefPose { position: [0.0; 3], orientation: q },
            EefPose { position: [0.0; 3], orientation: flipped },
            EefPose { position: [0.0; 3], orientation: q },
            EefPose { position: [0.0; 3], orientation: unnormalized },
        ];
        for frame in [RotationDeltaFrame::Base, RotationDeltaFrame::Body] {
            let options = PoseDeltaOptions { rotation_frame: frame, gripper: GripperConvention::OpenIsOne };
            let actions = oxe_actions_from_poses(&poses, &[1.0; 4], &options).unwrap();
            for action in &actions {
                assert_close(&action[..6], &[0.0; 6], 1e-15);
            }
        }
    }

    #[test]
    fn bad_poses_name_their_step() {
        let good = yaw_pose([0.0; 3], 0.0);
        let zero_quat = EefPose { position: [0.0; 3], orientation: Quat { x: 0.0, y: 0.0, z: 0.0, w: 0.0 } };
        let nan_position = EefPose { position: [0.0, f64::NAN, 0.0], ..good };
        let options = PoseDeltaOptions::default();
        assert_eq!(
            oxe_actions_from_poses(&[good, zero_quat], &[1.0; 2], &options),
            Err(NormalizeError::DegenerateQuaternion { norm: 0.0 }.in_step(1))
        );
        assert_eq!(
            oxe_actions_from_poses(&[nan_position, good], &[1.0; 2], &options),
            Err(NormalizeError::NonFinite { quantity: "end-effector position" }.in_step(0))
        );
        assert_eq!(
            oxe_actions_from_poses(&[good, good], &[1.0, f64::NAN], &options),
            Err(NormalizeError::NonFinite { quantity: "gripper value" }.in_step(1))
        );
    }
}
