# handeye synth scenario: UR5e eye-in-hand, chessboard, preset single_axis —
# rotations about one vertical axis through the board centre (planar motion): Table 1 says R_X is determined, t_X only up to t_perp + alpha n.
# Same robot, camera and board as ur5e_chessboard.yaml; shorter (8 stations, 640x480 at 15 fps).
#   handeye synth config/scenarios/ur5e_single_axis.yaml --out /tmp/ur5e_single_axis
seed: 11
setup: eye-in-hand
hand_eye:
  translation_m: [0.035, -0.062, 0.048]
  rpy_deg: [1.5, -2.0, 91.0]
robot:
  # Universal Robots UR5e, standard DH as published by Universal Robots.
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
  frame_rate_hz: 15
  noise_sigma: 1.5
scene:
  view_distance_m: 0.45
  chessboards:
    - {inner_cols: 9, inner_rows: 6, square_m: 0.025}
trajectory:
  home_deg: [0, -100, 100, -90, -90, 0]
  preset: single_axis
  stations: 8
  move_s: 1.0
  dwell_s: 0.5
  axis: [0, 0, 1]
  max_angle_deg: 25
  max_translation_m: 0.06
