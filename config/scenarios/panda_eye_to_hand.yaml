# handeye synth scenario: a Franka Emika Panda (URDF) holding a chessboard and an AprilTag in
# front of a fixed camera (eye-to-hand), general motions.
#   handeye synth config/scenarios/panda_eye_to_hand.yaml --out /tmp/panda
seed: 5
setup: eye-to-hand
# The true T_base_cam: the camera 0.55 m from the flange at home, looking at it from the front,
# 25 degrees down.
hand_eye:
  translation_m: [0.962, 0.0, 0.739]
  rpy_deg: [-115.0, 0.0, 90.0]
robot:
  urdf: {file: ../robots/panda.urdf, base_link: panda_link0, tip_link: panda_link8}
joint_states:
  rate_hz: 500
  encoder_noise_rad: 2.0e-6
camera:
  width: 640
  height: 480
  fx: 580.0
  fy: 580.0
  cx: 318.0
  cy: 242.0
  distortion: [0.06, -0.11, 0.0, 0.0, 0.03]
  frame_rate_hz: 20
  format: gray
  clock_offset_us: -12000
  noise_sigma: 2.0
scene:
  view_distance_m: 0.55
  chessboards:
    - {inner_cols: 7, inner_rows: 6, square_m: 0.02}
  apriltags:
    - {id: 3, size_m: 0.04, pose: {translation_m: [0.18, 0.05, 0.0]}}
trajectory:
  home: [0, -0.3, 0, -2.2, 0, 1.9, 0.785]
  preset: general
  stations: 12
  move_s: 1.2
  dwell_s: 0.5
  max_angle_deg: 25
  max_translation_m: 0.06
