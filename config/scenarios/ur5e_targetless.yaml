# handeye synth scenario: UR5e eye-in-hand over a cluttered table with no calibration target:
# textured boxes at different depths on a textured plane, for targetless calibration (KLT
# tracks, structure from motion up to scale). General motions.
#   handeye synth config/scenarios/ur5e_targetless.yaml --out /tmp/ur5e_targetless
seed: 21
setup: eye-in-hand
hand_eye:
  translation_m: [0.035, -0.062, 0.048]
  rpy_deg: [1.5, -2.0, 91.0]
robot:
  dh:
    convention: standard
    joints:
      - {name: shoulder_pan_joint,  d_m: 0.1625,  alpha_deg: 90,  lower: -360, upper: 360}
      - {name: shoulder_lift_joint, a_m: -0.425,                   lower: -360, upper: 360}
      - {name: elbow_joint,         a_m: -0.3922,                  lower: -180, upper: 180}
      - {name: wrist_1_joint,       d_m: 0.1333,  alpha_deg: 90,  lower: -360, upper: 360}
      - {name: wrist_2_joint,       d_m: 0.0997,  alpha_deg: -90, lower: -360, upper: 360}
      - {name: wrist_3_joint,       d_m: 0.0996,                   lower: -360, upper: 360}
camera:
  fx: 610.0
  fy: 610.0
  cx: 321.3
  cy: 238.7
  distortion: [-0.08, 0.05, 0.0004, -0.0003, 0.0]
  frame_rate_hz: 30
  noise_sigma: 1.5
scene:
  # The scene frame's z axis points away from the camera at home: smaller z is nearer.
  view_distance_m: 0.55
  planes:
    - {size_m: [0.9, 0.7], texture_seed: 1, pose: {translation_m: [0, 0, 0.10]}}
  boxes:
    - {size_m: [0.12, 0.10, 0.12], texture_seed: 2, pose: {translation_m: [-0.12, -0.06, 0.04]}}
    - {size_m: [0.10, 0.14, 0.20], texture_seed: 3, pose: {translation_m: [0.13, 0.05, 0.0], rpy_deg: [0, 0, 25]}}
    - {size_m: [0.08, 0.08, 0.08], texture_seed: 4, pose: {translation_m: [0.0, 0.12, 0.06]}}
trajectory:
  home_deg: [0, -100, 100, -90, -90, 0]
  profile: continuous
  preset: general
  stations: 10
  move_s: 1.5
  max_angle_deg: 15
  max_translation_m: 0.05
