# handeyed configuration (installed as /etc/handeyed/handeyed.yaml). Run:
#   handeyed --config /etc/handeyed/handeyed.yaml [--lcm-url URL] [--state-dir DIR]
#   handeyed --config FILE --replay LOG [--record OUT.lcm]     (a recorded log, as fast as it can)
# The sections robot, joint_states, camera and scene are those of a `handeye synth` scenario
# (config/scenarios/README.md), so a scenario file is also a valid configuration; hand_eye and
# trajectory are then ignored. Every key of `daemon` is optional; the values below are the
# defaults. A bad configuration is refused at start with every problem listed (file, line,
# key, why), exit status 2.
setup: eye-in-hand          # eye-in-hand (camera on the flange) or eye-to-hand (camera fixed)

robot:
  # The arm whose joint states arrive on joint_states.channel: a DH table (as here, a UR5e)
  # or `urdf: {file, base_link, tip_link}`; optional `tool` (a fixed flange-to-tool pose).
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
  channel: JOINT_STATES     # bot_core.joint_state_t, joints matched by name

camera:
  # Intrinsics (pixels) and distortion [k1, k2, p1, p2, k3] of the images on `channel`
  # (bot_core.image_t: GRAY, RGB, BGR or MJPEG); an image of another size is refused.
  width: 640
  height: 480
  fx: 610.0
  fy: 610.0
  cx: 321.3
  cy: 238.7
  distortion: [-0.08, 0.05, 0.0004, -0.0003, 0.0]
  channel: CAMERA

scene:
  # The calibration target: the first chessboard defines the reference frame.
  chessboards:
    - {inner_cols: 9, inner_rows: 6, square_m: 0.025}

daemon:
  # Output channels (handeye.estimate_t, conditioning_t, status_t) and the command channel
  # (handeye.command_t: reset, save, pause, resume; acknowledged in status_t.last_request_id).
  estimate_channel: HANDEYE_ESTIMATE
  conditioning_channel: HANDEYE_CONDITIONING
  status_channel: HANDEYE_STATUS
  command_channel: HANDEYE_COMMAND
  # calibration.json (the latest result, schema of `handeye calibrate --output`) and
  # state.json (the stations, versioned and checksummed) live here; --state-dir overrides it.
  state_dir: /var/lib/handeyed
  status_rate_hz: 1.0       # status_t heartbeat (bus clock), also sent on every change
  save_every: 1             # stations between state writes (also on save, SIGTERM, SIGINT)
  log_level: info           # error, warning, info or debug; plain lines on stderr
  # Inputs: the clock offset of the camera, stamps too far ahead of the bus clock (refused and
  # counted), and how long an input may be silent while the other flows before status_t's
  # note says so (a camera that stopped, a robot driver that died).
  time_offset_s: 0.0        # camera clock minus robot clock is -this: added to image stamps
  max_stamp_ahead_s: 5.0
  input_timeout_s: 2.0
  # Station policy: a station is taken when the arm has been still for settle_s (stillness:
  # every joint within still_tolerance_rad, rad or m, of its value at t over t +- still_window_s)
  # and has moved at least min_rotation_deg or min_translation_m since the previous station.
  still_window_s: 0.1
  still_tolerance_rad: 2.0e-4
  settle_s: 0.3
  min_rotation_deg: 2.0
  min_translation_m: 0.01
  max_pending_frames: 64    # frames waiting for their joint states; the oldest is dropped
  # Target tracking: with track_target every frame is decoded and the target's corners are
  # followed from the last full detection (ViSP's KLT tracker, then PnP), and a station also
  # needs the target still over settle_s. Tracking is lost when too few corners survive or
  # their reprojection exceeds max_reprojection_px; the detector then runs on a later frame.
  track_target: false       # off: the arm alone judges stillness, frames are decoded only for stations
  target_still_px: 0.3      # the target is still while its corners move at most this (RMS) per frame
  redetect_every_frames: 10 # tracking lost: a full detection on at most one frame in this many
  track_window_px: 21       # side of the tracker's search window, pixels
  track_pyramid_levels: 3   # image pyramid levels above the full image; each doubles the reach
  track_min_points_fraction: 0.5  # lost when fewer than this fraction of the corners survive
  # Live bus: messages received (on the receive thread) and not yet handled; when a queue is
  # full its oldest message is dropped and counted in status_t.
  joint_state_queue: 500    # joint states: 2 s at 250 Hz
  image_queue: 30           # images: 1 s at 30 fps
  # Where live images come from: lcm (image_t on camera.channel), video:FILE (a video file
  # played at its own frame rate, as a camera would; relative to this file's folder) or
  # v4l2:DEVICE (e.g. v4l2:/dev/video0). Grabbed frames are stamped when the read returns, on
  # the clock LCM uses, and join the camera channel's queue; time_offset_s takes the camera's
  # latency out. Their size must be the camera section's. The robot driver must then stamp its
  # joint states on this host's clock too (synchronised, e.g. by chrony): a frame is matched to
  # the joints by stamp. A replay takes the log's images.
  image_source: lcm
  max_reprojection_px: 2.0  # target observations with a larger RMS reprojection are not used
  # Target or not: "target" detects the scene's chessboard (or AprilTag board) and measures the
  # camera poses in metres; "targetless" tracks points through every frame (ViSP's KLT with a
  # forward-backward and patch check) and reconstructs the camera poses up to one unknown
  # scale, solved with the hand-eye transform; "auto" is targetless when the scene section
  # names no target. Targetless keyframes: one per still period (settled, moved
  # min_rotation_deg or min_translation_m since the last keyframe) and on the moving arm every
  # keyframe_rotation_deg or keyframe_translation_m (these need time_offset_s right). The
  # reconstruction runs on its own thread; a keyframe that cannot be posed on the structure
  # starts a new segment with a new scale (status_t counts them and says why each began).
  mode: auto
  points_max: 300           # point tracks kept at most
  points_min: 200           # below this many, new features are detected in the empty regions
  points_window_px: 11      # side of the point tracker's Lucas-Kanade window, pixels
  points_coarse_window_px: 9 # ... on the pyramid levels above the full image (at most the above)
  # A new feature's corner strength must reach this: the smaller eigenvalue of its 15x15
  # patch's structure tensor, (grey levels / px)^2. Image noise of standard deviation s gives
  # about s^2 / 2, texture hundreds; without it the noise of a plain wall around a
  # chessboard would be tracked.
  points_min_corner_strength: 3.0
  # The parallax check: each frame's tracked steps, undistorted, are fitted with a plane's
  # homography and the epipole; a step that leaves the line from the epipole by more than
  # this (a point sliding along an occluding edge) is dropped, pixels; 0: off. The threshold
  # rises to 5 robust standard deviations of the frame's distances when the tracks are that
  # noisy; a frame the plane and epipole do not explain (fewer than 80 % of the tracks off the
  # plane agree) is not judged. It is exact with a plane most tracks lie near (a table, a
  # wall); on scattered depths it drops a few good tracks with the bad.
  points_max_parallax_px: 0.3
  keyframe_rotation_deg: 4.0
  keyframe_translation_m: 0.03
  reconstruction_window: 10 # newest keyframes the bundle adjustment after each keyframe moves
  # Estimation: station screening (consensus and the station test), the noise estimated from the
  # residuals, and the bounds on the predicted 1-sigma below which the status is converged
  # (rotation in degrees, translation as a fraction of the RMS camera-to-target distance).
  screening: true
  estimate_noise: true
  max_rotation_sigma_deg: 1.0
  max_translation_sigma_rel: 0.02
  # Degraded: once converged, this many newest stations in a row disagreeing with the estimate
  # (a bumped camera, a moved target). With auto_restart the daemon then forgets the older
  # stations and starts again from the disagreeing ones; otherwise it waits for a reset command.
  degraded_after: 3
  auto_restart: false
  max_stations: 200         # beyond this the oldest station is forgotten
  # Targetless: converged needs this many stations used, whatever the sigma. The predicted
  # sigma rests on the reconstruction's covariance, which only the residuals test, and a young
  # reconstruction can be off by more than it says without the residuals showing it: on the
  # synthetic chessboard routine the daemon was 0.55-0.66 deg off at 24-27 stations with a
  # sigma of 0.19 deg, until the residual test caught it at 28. At most max_stations.
  targetless_min_stations: 30
  # Live, the refinement runs on a thread of its own and starts at most this often (seconds);
  # the stations taken meanwhile join the next one. In the targetless mode every keyframe
  # revises the stations, and a refinement over 200 of them costs tens of milliseconds.
  refinement_interval_s: 1.0
  # Live, the most of one core the refinement may take over time, and in the targetless mode
  # the update of the reconstruction's joint covariance too (each): after a run that took c
  # seconds of CPU the next waits until c / this has passed. Over 200 stations each is a
  # factorisation cubic in them (a few tenths of a second); 1: no limit.
  background_cpu_fraction: 0.1
  # Next-motion advice in conditioning_t: the rotation of the end effector about the target
  # centre (axis in the end-effector frame, angle up to this) that would shrink the largest
  # predicted sigma, relative to its bound, most. Robot reach and joint limits are not checked.
  advice_max_angle_deg: 30.0
