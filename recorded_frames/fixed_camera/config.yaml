# rendered by: loadcam render --kind fixed --frames 150 --seed 3
vehicle:
  id: sim1
camera:
  model: pinhole
  image_size:
  - 640
  - 480
  camera_matrix:
  - - 554.26
    - 0.0
    - 319.5
  - - 0.0
    - 554.26
    - 239.5
  - - 0.0
    - 0.0
    - 1.0
  dist_coeffs:
  - 0.0
  - 0.0
  - 0.0
  - 0.0
  - 0.0
  diagonal_fov_deg: 78.0
  rotation_about_axis_deg: 0.0
  fps: 30.0
  fourcc: MJPG
  latency_ms: 40.0
mount:
  gimbal: fixed
  camera_from_attachment_m:
  - 0.0
  - 0.0
  - -0.05
  servo:
    roll_limit_deg: 35.0
    pitch_limit_deg: 35.0
    time_constant_s: 0.06
    us_per_rad: 636.6
    roll_channel: 6
    pitch_channel: 7
load:
  cable_visible: false
  cable_length_m: 1.0
  diameter_m: 0.1
  mass_kg: 0.126
  shape: sphere
detect:
  hsv_lo:
  - 0
  - 0
  - 0
  hsv_hi:
  - 179
  - 255
  - 60
  min_area_px: 40
  max_area_px: 0
  kernel_px: 5
  erode_iterations: 1
  dilate_iterations: 1
  min_circularity: 0.55
  min_solidity: 0.8
  size_gate: 2.0
  roi: true
  roi_scale: 3.0
  max_frame_fraction: 0.25
  lost_after_frames: 5
  sphere_correction: true
  min_axis_ratio: 0.6
  max_ellipse_residual_px: 1.0
  edge_fit: true
  merged_fit: true
  coarse: true
control:
  rate_hz: 100.0
  max_angle_deg: 30.0
  max_yaw_rate_deg_s: 180.0
  hover_throttle_us: 1360.0
  min_throttle_us: 1000.0
  max_throttle_us: 1900.0
  mass_kg: 0.84
  rcmap: AETR
  kp_xy_per_s2: 1.5
  ki_xy_per_s3: 0.15
  kd_xy_per_s: 2.0
  kp_z_per_s2: 2.0
  ki_z_per_s3: 0.4
  kd_z_per_s: 2.5
  kp_yaw_per_s: 1.0
  i_limit_xy_m_s2: 1.0
  i_limit_z_m_s2: 2.0
  i_zone_xy_m: 0.5
  d_filter_s: 0.05
  max_tilt_deg: 20.0
  max_tilt_rate_deg_s: 180.0
  max_accel_z_m_s2: 3.0
  max_throttle_rate_us_s: 800.0
  max_climb_m_s: 1.0
  max_descent_m_s: 0.7
  swing_gain: 1.5
  swing_rate_gain_s: null
  swing_filter_s: 0.1
  swing_max_offset_m: null
  swing_estimator: kalman
  swing_bridge_s: 0.3
  swing_meas_noise_rad: 0.02
  swing_process_noise: 2.0
  swing_gate_sigma: 6.0
  load_timeout_s: null
  pose_source: bus
  pose_timeout_s: 0.2
  pose_jump_m: 0.5
  failsafe_hold_s: 2.0
  failsafe_descent_us: 40.0
  manual_source: rc
  manual_timeout_s: 0.5
  stick_deadband_us: 100.0
  mode_channel: 0
  mode_channel_modes:
  - manual
  - position_hold
  - swing_free_loiter
  arm_channel: 5
  arm_us: 1800.0
  disarm_us: 1000.0
  arm_confirm_s: 2.0
  initial_mode: position_hold
  traj_lead_in_s: 3.0
  state_hz: 20.0
capture:
  reconnect_min_s: 0.5
  reconnect_max_s: 5.0
bus:
  mode: peer
  listen:
  - tcp/127.0.0.1:7447
  connect: []
  ground_listen: []
  multicast_scouting: false
  zenoh_config: ''
  preview_hz: 2.0
  status_hz: 2.0
fc:
  url: sim
  timeout_s: 0.1
  retries: 2
  msp_version: 1
  reconnect_min_s: 0.1
  reconnect_max_s: 2.0
  down_after: 3
  max_payload: 4096
blackbox:
  dir: logs
  max_bytes: 50000000
  flush_s: 0.5
  enabled: true
  keep_files: 20
sim:
  physics_hz: 500.0
  start_ned_m:
  - 0.0
  - 0.0
  - -1.8
  min_load_height_m: 0.5
  gear_height_m: 0.15
  max_thrust_to_weight: 2.5
  motor_time_constant_s: 0.03
  attitude_omega_rad_s: 15.0
  attitude_damping: 0.9
  attitude_max_rate_deg_s: 300.0
  yaw_time_constant_s: 0.1
  rc_deadband_us: 0.0
  vehicle_drag_n_s2_m2: 0.05
  load_drag_n_s2_m2: 0.005
  wind_ned_m_s:
  - 0.0
  - 0.0
  - 0.0
  gust_sigma_m_s: 0.0
  gust_tau_s: 2.0
  pose_rate_hz: 100.0
  pose_noise_m: 0.002
  attitude_noise_deg: 0.1
  truth_rate_hz: 100.0
  jpeg_quality: 90
  seed: 1
security:
  keys_dir: ''
  ground_listen: tls/0.0.0.0:7448
  ground_user: ground
  mtls: true
