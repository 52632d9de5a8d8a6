# handeye synth scenario: ur5e_chessboard.yaml with an AprilTag board instead of the chessboard:
# four tag36h11 tags of 8 cm on a 30 cm board, a UR5e with a camera on its flange
# (eye-in-hand), a short calibration routine (10 stations, 15 fps, no supersampling, so that
# the daemon's test renders it in seconds). Keys are documented in config/scenarios/README.md.
# Run:
#   handeye synth config/scenarios/ur5e_apriltag.yaml --out /tmp/ur5e_apriltag
seed: 7
setup: eye-in-hand
# The true hand-eye transform T_ee_cam (eye-in-hand) or T_base_cam (eye-to-hand).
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
joint_states:
  channel: JOINT_STATES
  rate_hz: 250
  encoder_noise_rad: 1.0e-5
camera:
  width: 640
  height: 480
  fx: 610.0
  fy: 610.0
  cx: 321.3
  cy: 238.7
  distortion: [-0.08, 0.05, 0.0004, -0.0003, 0.0]
  frame_rate_hz: 15
  channel: CAMERA
  format: mjpeg
  jpeg_quality: 92
  clock_offset_us: 0
  exposure_noise: 0.02
  noise_sigma: 1.5
  blur_sigma_px: 0.4
  supersampling: 1
  drop_probability: 0.01
scene:
  # No pose: the board is placed view_distance_m in front of the camera at home.
  view_distance_m: 0.45
  apriltag_boards:
    # Tag centres 15 cm apart; 2 bits (2 cm) of white around each tag's black square, and a
    # 1.5 cm margin: 30 cm x 30 cm of board.
    - family: tag36h11
      margin_m: 0.015
      tags:
        - {id: 0, size_m: 0.08, position_m: [-0.075, -0.075, 0], rpy_deg: [0, 0, 0]}
        - {id: 1, size_m: 0.08, position_m: [0.075, -0.075, 0], rpy_deg: [0, 0, 0]}
        - {id: 2, size_m: 0.08, position_m: [-0.075, 0.075, 0], rpy_deg: [0, 0, 0]}
        - {id: 3, size_m: 0.08, position_m: [0.075, 0.075, 0], rpy_deg: [0, 0, 0]}
trajectory:
  profile: quintic
  # Flange pointing down at the table.
  home_deg: [0, -100, 100, -90, -90, 0]
  preset: calibration_routine
  stations: 10
  move_s: 1.0
  dwell_s: 0.6
  max_angle_deg: 22
  max_translation_m: 0.05
