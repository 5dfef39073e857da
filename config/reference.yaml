# loadcam configuration reference: every key, its default, its range and what it means.
# GENERATED from loadcam/config.py by `python -m loadcam.tools.config_reference`; do not edit.
# A vehicle file needs only the keys it changes (see config/example.yaml); unknown keys and
# out-of-range values are errors that name the key. Units are in the key names.
vehicle:
  id: "sim1"  # vehicle id used in Zenoh keys: [a-z0-9_-]+
camera:
  model: "pinhole"  # [pinhole | fov_linear] camera model
  image_size: [640, 480]  # [16..8192] [width, height] px
  camera_matrix: [[554.26, 0.0, 319.5], [0.0, 554.26, 239.5], [0.0, 0.0, 1.0]]  # 3x3 intrinsics [[fx,0,cx],[0,fy,cy],[0,0,1]] (pinhole)
  dist_coeffs: [0.0, 0.0, 0.0, 0.0, 0.0]  # OpenCV distortion k1 k2 p1 p2 [k3 ...] (pinhole)
  diagonal_fov_deg: 78.0  # [1.0..179.0] fov_linear: diagonal FOV
  rotation_about_axis_deg: 0.0  # [-360.0..360.0] camera rotation about its optical axis vs the default mount
  fps: 30.0  # [1.0..1000.0] capture rate requested from a real camera
  fourcc: "MJPG"  # capture pixel format requested from a real camera
  latency_ms: 40.0  # [0.0..1000.0] capture-to-grab latency
mount:
  gimbal: "level"  # [level | servo | fixed] gimbal mode
  camera_from_attachment_m: [0.0, 0.0, -0.05]  # [-5.0..5.0] camera position relative to the cable attachment point, body FRD
  servo:  # servo gimbal model
    roll_limit_deg: 35.0  # [0.0..90.0] servo gimbal roll travel, +-
    pitch_limit_deg: 35.0  # [0.0..90.0] servo gimbal pitch travel, +-
    time_constant_s: 0.06  # [0.0..2.0] first-order servo lag
    us_per_rad: 636.6  # [1.0..5000.0] PWM gain: µs per rad of servo angle around 1500 µs
    roll_channel: 6  # [5..18] RC channel (1-based) driving the roll servo
    pitch_channel: 7  # [5..18] RC channel (1-based) driving the pitch servo
load:
  cable_length_m: 1.0  # [0.05..50.0] attachment point to load centre
  diameter_m: 0.1  # [0.005..5.0] the load's size across
  mass_kg: 0.126  # [0.0..100.0] load mass (simulator, controller defaults)
  shape: "sphere"  # [sphere | box] load shape (renderer)
  cable_diameter_m: 0.003  # [0.0002..0.05] the cable's thickness (renderer; the detector's slit size)
  cable_rgb: [40, 40, 40]  # [0..255] the cable's colour, R G B
  cable_visible: true  # whether the camera sees the cable (its colour and thickness above); false for a line too thin to show (monofilament) or a scene drawn without one: the detector then takes no evidence from the cord
detect:
  hsv_lo: [0, 0, 0]  # HSV lower bound
  hsv_hi: [179, 255, 60]  # HSV upper bound
  min_area_px: 40  # [1..10000000] smallest blob area accepted
  max_area_px: 0  # [0..100000000] largest blob area; 0 = no limit
  kernel_px: 5  # [1..51] morphology kernel size (elliptic)
  erode_iterations: 1  # [0..10] erosion passes (opening)
  dilate_iterations: 1  # [0..10] dilation passes
  min_circularity: 0.55  # [0.0..1.0] soft gate on the convex hull's 4*pi*A/P^2; 0 disables
  min_solidity: 0.6  # [0.0..1.0] soft gate on the blob's area / its convex hull's; 0 disables
  min_fill: 0.66  # [0.0..1.0] soft gate on the share of the fitted ellipse the blob fills
  size_gate: 2.0  # [0.0..100.0] accept blobs whose area is within [1/g, g] x the size expected from cable length and load diameter; 0 disables
  roi: true  # search a window around the prediction while tracking
  roi_scale: 3.0  # [1.5..50.0] ROI side as a multiple of the blob size
  max_frame_fraction: 0.25  # [0.0001..1.0] largest blob as a share of the image (a black frame is not a load)
  lost_after_frames: 5  # [1..1000] misses in a row before the tracker drops its prediction
  sphere_correction: true  # move the blob centroid to the projection of the sphere's centre (off-axis ellipse)
  min_axis_ratio: 0.6  # [0.0..1.0] soft gate on the fitted ellipse's minor/major axis; 0 disables
  max_ellipse_residual_px: 1.0  # [0.0..100.0] soft gate on the RMS distance of the outline's inliers from the robustly fitted ellipse, px; 0 disables
  max_outline_mismatch: 0.35  # [0.0..2.0] soft gate on how far the fitted ellipse's shape (axis ratio and direction) is from the outline a sphere projects to at that pixel (0 = same, 0.31 = a circle against a 0.75 ellipse, 0.45 against a 0.6 one); needs the tracker's geometry; 0 disables
  min_shading: 0.01  # [0.0..1.0] soft gate on the load's shading while acquiring: the spread of V a lit sphere's normals explain across the inner 70 % of the blob, over its mean V (a sphere 0.007-0.3, a flat patch of the same outline about 0.01); 0.04 is needed when the outline is off the sphere's; needs the tracker's geometry; 0 disables (for a flat printed target)
  min_cord_across: 0.1  # [0.0..1.0] soft gate while acquiring, when load.cable_rgb is outside the HSV range (a light cord on a dark load, a dark one on a coloured load): the share of the cord's image over the blob, from the load's top to its rim, that shows it (out of the range or of another grey: a flat patch has none there); set load.cable_rgb to your cord's colour; needs the tracker's geometry; 0 disables
  edge_fit: true  # a blob cut by the image edge: centre from the ellipse fitted to its uncut outline
  merged_fit: true  # a blob too big or not round: look for the load's rim in its outline (merged with a patch)
  coarse: true  # full-frame search: find candidate regions on a half-size image first
  adaptive: false  # re-centre the V window on the load's own pixels of confident detections (auto-exposure, clouds; docs/vision.md); off until the benchmark shows it helps
  v_floor_contrast: 1.6  # [0.0..20.0] a light load's V floor (hsv_lo V > 0) follows the exposure down: it is lowered to this x the frame's median V when that is lower (auto-exposure, a cloud darken the ground and the load alike); never raised; 0 disables
  v_ceiling_contrast: 0.6  # [0.0..1.0] a dark load's V ceiling (hsv_lo V = 0) follows the exposure down: it is lowered to this x the frame's median V when that is lower (a dark frame's ground would enter the mask and join the load); never raised; 0 disables
  min_score: 0.3  # [0.0..1.0] accept the best blob whose score (size x shape x distance to the prediction, each a soft gate that is 0.5 at its key's value) is at least this; the message's confidence
control:
  rate_hz: 100.0  # [1.0..1000.0] control loop rate
  max_angle_deg: 30.0  # [1.0..80.0] eq 4.16: RC span is +-max angle
  max_yaw_rate_deg_s: 180.0  # [1.0..2000.0] eq 4.22: RC span yaw rate
  hover_throttle_us: 1360.0  # [1000.0..2000.0] eqs 4.19-4.20
  min_throttle_us: 1000.0  # [900.0..1500.0] lowest throttle sent
  max_throttle_us: 1900.0  # [1000.0..2100.0] highest throttle sent
  mass_kg: 0.84  # [0.01..100.0] vehicle with the load attached
  rcmap: "AETR"  # the FC's channel order for SET_RAW_RC (letters A E T R)
  kp_xy_per_s2: 2.0  # [0.0..50.0] eq 4.13 horizontal P: m/s^2 per m
  ki_xy_per_s3: 0.15  # [0.0..50.0] eq 4.13 horizontal I: m/s^2 per m.s
  kd_xy_per_s: 2.5  # [0.0..50.0] eq 4.13 horizontal D: m/s^2 per m/s
  kp_z_per_s2: 2.0  # [0.0..50.0] eq 4.13 vertical P
  ki_z_per_s3: 0.4  # [0.0..50.0] eq 4.13 vertical I (learns hover throttle)
  kd_z_per_s: 2.5  # [0.0..50.0] eq 4.13 vertical D
  kp_yaw_per_s: 1.0  # [0.0..50.0] eq 4.21 heading P: rad/s per rad
  i_limit_xy_m_s2: 1.0  # [0.0..20.0] anti-windup: largest horizontal I term
  i_limit_z_m_s2: 2.0  # [0.0..20.0] anti-windup: largest vertical I term
  i_zone_xy_m: 0.5  # [0.0..100.0] horizontal I only while |error| is below this; 0 = always
  d_filter_s: 0.05  # [0.0..2.0] first-order filter on the measured rate
  max_tilt_deg: 20.0  # [1.0..80.0] tilt command limit (<= max_angle_deg)
  max_tilt_rate_deg_s: 180.0  # [1.0..5000.0] roll/pitch command slew limit
  max_accel_z_m_s2: 3.0  # [0.1..20.0] vertical acceleration command limit
  max_throttle_rate_us_s: 800.0  # [1.0..100000.0] throttle slew limit
  max_climb_m_s: 1.0  # [0.0..20.0] height reference climbs at most this fast; 0 = no limit
  max_descent_m_s: 0.7  # [0.0..20.0] height reference descends at most this fast; 0 = no limit
  swing_gain: 2.0  # [0.0..5.0] k_psl: setpoint moves by k_psl*(load-vehicle); used as is while w <= 2.6*wn (L >= 0.98 m at kp_xy 1.5), times (2.6*wn/w)^4 for shorter cables; 0 = off
  swing_rate_gain_s: null  # [0.001..10.0] lead tau on the swing rate; null = auto: k_psl*tau = 1.4/wn (1.14 s at kp_xy 1.5)
  swing_filter_s: 0.1  # [0.0..5.0] first-order filter on the setpoint offset
  swing_max_offset_m: null  # [0.001..20.0] offset limit; null = 1.0*L
  swing_estimator: "kalman"  # [kalman | none] pendulum Kalman filter, or raw load (thesis)
  swing_bridge_s: 0.3  # [0.0..2.0] longest detection gap the filter bridges
  swing_meas_noise_rad: 0.02  # [0.0001..1.0] load angle measurement noise
  swing_process_noise: 2.0  # [0.0..1000.0] swing accel noise, rad^2/s^3
  swing_gate_sigma: 6.0  # [0.0..100.0] refuse a load angle this many sigma off the filter; 0 = off
  swing_law: "accel"  # [accel | offset] accel: swing feedback on the acceleration command, placed on the vehicle + pendulum model (swing_damping_ratio); offset: eq 7.34 setpoint offset (swing_gain)
  swing_damping_ratio: 0.3  # [0.0..1.0] accel law: closed-loop damping ratio of the pendulum mode
  swing_accel_scale: 1.0  # [0.0..3.0] accel law: scale on the placed swing gains (1 = as placed)
  swing_lead_s: 0.1  # [0.0..0.5] accel law: damp the swing predicted this far ahead (the attitude loop's lag)
  fc_attitude_omega_rad_s: null  # [1.0..200.0] accel law: the FC's angle-mode response the swing gains are placed on (natural frequency); null = an ideal attitude loop (the closed form, control.md)
  fc_attitude_damping: 0.25  # [0.05..3.0] accel law: damping ratio of that angle-mode response
  fc_attitude_delay_s: 0.0  # [0.0..0.3] accel law: delay of that response (RC link + FC)
  attitude_mismatch_m_s2: 1.5  # [0.0..20.0] flag attitude_mismatch and hold the swing term off while the vehicle's acceleration (pose) and the one the FC's attitude gives differ by more than this (low-passed 0.5 s; 1.5 = a horizon ~8 deg off); 0 = no check
  attitude_mismatch_s: 1.0  # [0.0..30.0] ... for longer than this
  swing_reference: "absolute"  # [absolute | equilibrium] damp the whole swing angle, or the swing about the lean the path's acceleration needs (trajectories)
  swing_shaper: "zvd"  # [none | zv | zvd] input shaping of setpoint steps and trajectories in the swing-free modes
  swing_shaper_min_cable_m: 1.0  # [0.0..20.0] the shaper is built for a cable at least this long: a shorter one gets the longer shaper, which smooths a trajectory more (less lean, more tracking error); 0 = always the cable's own
  adapt_cable: false  # the swing gains follow the cable length identified in flight
  cable_warn_fraction: 0.1  # [0.01..1.0] warn (flag cable_mismatch) when the identified length is this far from load.cable_length_m
  load_timeout_s: null  # [0.001..5.0] load stale after; null = 3 camera frames
  load_stream_timeout_s: null  # [0.001..5.0] no load message at all for this long (tracker gone): swing term off at once, no bridging; null = 3 camera frames
  pose_source: "bus"  # [bus | msp] vehicle/pose on the bus or MSP GPS
  pose_timeout_s: 0.2  # [0.005..5.0] pose older than this is stale
  pose_jump_m: 0.5  # [0.01..100.0] a pose this far from the last is rejected
  failsafe_hold_s: 2.0  # [0.0..60.0] failsafe: level + hover this long
  failsafe_descent_us: 40.0  # [0.0..500.0] failsafe: then hover minus this
  manual_source: "rc"  # [rc | bus] pilot radio via MSP_RC, or control/manual
  manual_timeout_s: 0.5  # [0.05..10.0] control/manual older than this: failsafe
  stick_deadband_us: 100.0  # [5.0..500.0] stick move that hands over to manual
  rc_echo_s: 0.1  # [0.0..1.0] manual_source rc: MSP_RC within the deadband of any frame sent this recently is loadcam's own echo, not the pilot (the FC's RX task reads back late)
  mode_channel: 0  # [0..18] RC channel (1-based) of the mode switch; 0 = none
  mode_channel_modes: ["manual", "position_hold", "swing_free_loiter"]  # modes of the switch positions, low to high (1000-2000 split evenly)
  arm_channel: 5  # [5..18] RC channel (1-based) that arms the FC
  arm_us: 1800.0  # [1000.0..2000.0] arm channel value when armed
  disarm_us: 1000.0  # [1000.0..2000.0] arm channel value when disarmed
  arm_confirm_s: 3.0  # [0.1..60.0] the FC must report armed within this, or loadcam disarms (until then: idle throttle, arm switch re-toggled every second)
  initial_mode: "position_hold"  # [manual | position_hold] mode at start (never armed)
  traj_lead_in_s: 3.0  # [0.0..60.0] smooth move onto a trajectory's start
  state_hz: 20.0  # [0.5..1000.0] control/state publish rate
capture:
  reconnect_min_s: 0.5  # [0.01..60.0] camera reconnect backoff start
  reconnect_max_s: 5.0  # [0.01..600.0] camera reconnect backoff cap
  first_frame_timeout_s: 10.0  # [0.0..3600.0] a camera that gives no first frame within this stops the command (exit 1; systemd restarts it); after the first frame it reconnects for ever; 0 = never stop
bus:
  mode: "peer"  # [peer | client] Zenoh session mode
  listen: ["tcp/127.0.0.1:7447"]  # endpoints the local processes listen on
  connect: []  # endpoints to connect to (retried forever)
  ground_listen: []  # extra endpoints for the ground link (e.g. tls/0.0.0.0:7448)
  multicast_scouting: false  # Zenoh multicast scouting
  zenoh_config: ""  # optional Zenoh JSON5 file merged first (TLS, auth, ACL)
  preview_hz: 2.0  # [0.0..60.0] preview JPEG rate while subscribed
  status_hz: 2.0  # [0.1..50.0] status message rate
  command_rate_hz: 20.0  # [0.1..100000.0] on-demand topics (control/mode, config/detect, ...): messages/s a process takes per topic; the excess is dropped before decoding and counted as rate_limited
  command_burst: 200  # [1..1000000] on-demand messages taken back to back before the rate bites
  max_message_bytes: 65536  # [1024..16777216] largest JSON message taken; bigger ones are dropped undecoded (too_big)
fc:
  url: "sim"  # flight-controller link: serial:///dev/ttyX?baud=N, tcp://H:P, sim
  timeout_s: 0.1  # [0.001..10.0] per-request reply timeout
  retries: 2  # [0..20] retries per request before it fails
  msp_version: 1  # [1 | 2] MSP version of requests (replies follow the FC)
  reconnect_min_s: 0.1  # [0.01..10.0] first backoff after a link loss
  reconnect_max_s: 2.0  # [0.01..60.0] backoff cap (doubles up to it)
  down_after: 3  # [0..100] timed-out requests in a row that count as a lost link; 0 = never
  max_payload: 4096  # [64..65535] largest MSP payload accepted, bytes
  sim_serial_rate_hz: 1000.0  # [0.0..10000.0] the simulated FC answers one MSP command per run of its serial task at this rate, as Betaflight does at serial_update_rate_hz (default 100; docs/fc-setup.md asks for 1000); 0 = answer at once
blackbox:
  dir: "logs"  # folder for black-box CSV logs
  max_bytes: 50000000  # [10000..10000000000] rotate at this size
  flush_s: 0.5  # [0.01..1.0] flush period
  enabled: true  # write a black-box CSV while `loadcam control` runs
  keep_files: 20  # [1..10000] rotated logs kept (oldest deleted)
sim:
  physics_hz: 500.0  # [100.0..5000.0] simulator RK4 step rate
  cable_length_m: null  # [0.05..50.0] the simulated cable's true length; null = load.cable_length_m (set it to fly with a wrong config)
  start_ned_m: [0.0, 0.0, -1.8]  # [-1000.0..0.0] vehicle start, NED
  min_load_height_m: 0.5  # [0.0..100.0] start higher if the load would hang lower than this
  gear_height_m: 0.15  # [0.01..5.0] attachment point height when the vehicle stands landed
  max_thrust_to_weight: 2.5  # [1.05..10.0] thrust at full throttle / weight
  motor_time_constant_s: 0.03  # [0.001..1.0] first-order thrust lag
  attitude_omega_rad_s: 15.0  # [1.0..200.0] angle-mode natural frequency
  attitude_damping: 0.9  # [0.1..3.0] angle-mode damping ratio
  attitude_max_rate_deg_s: 300.0  # [10.0..2000.0] roll/pitch rate limit
  yaw_time_constant_s: 0.1  # [0.005..2.0] yaw-rate first-order lag
  rc_deadband_us: 0.0  # [0.0..100.0] FC stick deadband around 1500
  vehicle_drag_n_s2_m2: 0.05  # [0.0..10.0] quadratic drag, vehicle
  load_drag_n_s2_m2: 0.005  # [0.0..10.0] quadratic drag, load
  wind_ned_m_s: [0.0, 0.0, 0.0]  # [-30.0..30.0] mean wind, NED
  gust_sigma_m_s: 0.0  # [0.0..20.0] gust std per axis (0 = calm)
  gust_tau_s: 2.0  # [0.05..60.0] gust correlation time
  pose_rate_hz: 100.0  # [20.0..1000.0] vehicle/pose (mocap-like) rate
  pose_noise_m: 0.002  # [0.0..1.0] vehicle/pose position noise std
  pose_vel_noise_m_s: 0.0  # [0.0..5.0] vehicle/pose velocity noise std (0: the true velocity)
  attitude_noise_deg: 0.1  # [0.0..10.0] FC attitude noise std
  fc_horizon_error_deg: [0.0, 0.0]  # [-30.0..30.0] the FC's attitude estimate is off by (roll, pitch): angle mode holds the wrong horizon (true attitude = command - error) and the FC reports true + error
  truth_rate_hz: 100.0  # [1.0..1000.0] sim/truth rate
  jpeg_quality: 90  # [10..100] camera/frame JPEG quality
  seed: 1  # [0..2147483647] noise and gust seed
  sitl_rt_priority: 20  # [0..98] --fc betaflight-sitl: SCHED_FIFO priority of the bridge process (physics + FDM) and the firmware, loadcam control one below; 0 = normal scheduling (also what runs, with one warning line, where real-time priority is not permitted)
  airframe:  # rigid-body QUADX for --fc betaflight-sitl
    inertia_kg_m2: [0.006, 0.006, 0.011]  # [1e-05..10.0] principal moments of inertia about body x, y, z
    arm_length_m: 0.225  # [0.03..2.0] centre to motor axis (450 mm frame)
    thrust_curve_expo: 0.7  # [0.0..1.0] motor thrust T_max*(k u^2 + (1-k) u) of command u: k
    yaw_torque_per_thrust_m: 0.016  # [0.0..0.2] rotor drag torque per newton of thrust (yaw authority)
    rate_damping_n_m_s: 0.0  # [0.0..1.0] aerodynamic damping of the body rates, N m per rad/s
    roll_pitch_rate_deg_s: 200.0  # [10.0..2000.0] firmware roll/pitch rate at full stick (linear curve)
    pid_profile: "quad450"  # [default | quad450] PID profile in the generated config: Betaflight's defaults, or quad450 (yaw P 135, angle_p_gain 100, angle_feedforward 0: see loadcam/sim/sitl.py)
security:
  keys_dir: ""  # folder written by `loadcam keys` (CA, certificates, credentials)
  ground_listen: "tls/0.0.0.0:7448"  # the gateway's TLS endpoint for the ground laptop
  ground_user: "ground"  # user name the ground laptop authenticates with
  mtls: true  # require the ground laptop's client certificate (mutual TLS)
estimate:
  model: ""  # swing model file from `loadcam train` (echo state network); '' = none
  max_error_rad: 0.1  # [0.0..1.0] a camera-free swing estimate is used only below this predicted error
  physics: true  # use the physics predictor (pendulum on measured acceleration)
  physics_error_rate_rad_s: null  # [0.0001..10.0] predictor's error growth; null = the model file's, else 0.05
  online: true  # refine the network's readout in flight while vision is valid
  forget_s: 300.0  # [1.0..1000000.0] on-line refinement forgetting time
  accel_filter_s: 0.0  # [0.0..1.0] low-pass on the acceleration from pose velocities; 0 = none
  extrapolation_margin: 0.25  # [0.0..10.0] inputs beyond the training range by this share: network unused
