# loadcam — an example vehicle config for the drone (copy to /etc/loadcam/vehicle.yaml and
# edit). Every key and its range: `.venv/bin/python -c "from loadcam.config import describe; ..."`
# or loadcam/config.py. Units are in the key names; degrees and µs only here at the edge.
vehicle:
  id: quad1                      # used in every Zenoh key: loadcam/quad1/...

camera:
  # From `loadcam calibrate --images DIR --board 9x6 --square-m 0.025 --out THIS` (it sets
  # model, image_size, camera_matrix and dist_coeffs here and keeps the rest of the file)
  # (these values are the simulated camera's, calib/sim_camera.yaml: replace with yours).
  model: pinhole
  image_size: [640, 480]
  camera_matrix:
  - [521.1442, 0.0, 323.0985]
  - [0.0, 519.5197, 236.491]
  - [0.0, 0.0, 1.0]
  dist_coeffs: [-0.210677, 0.09255, 0.000718, -0.000946, -0.017254]
  rotation_about_axis_deg: 0     # image top towards the nose
  fps: 30
  fourcc: MJPG

mount:
  gimbal: level                  # level | servo | fixed
  camera_from_attachment_m: [0.0, 0.0, -0.05]

load:
  cable_length_m: 1.0
  diameter_m: 0.10

detect:                          # tune on the ground with `loadcam tune`
  hsv_lo: [0, 0, 0]
  hsv_hi: [179, 255, 60]
  min_area_px: 40

control:
  rate_hz: 100
  max_angle_deg: 30              # must equal the FC's angle-mode limit
  hover_throttle_us: 1360
  mass_kg: 0.84
  rcmap: AETR                    # the FC's `map` (Betaflight CLI), see docs/fc-setup.md

bus:
  mode: peer
  listen: [tcp/127.0.0.1:7447]   # the drone's processes talk on loopback only
  connect: []
  multicast_scouting: false

fc:
  url: serial:///dev/loadcam-fc?baud=115200    # the udev rule in deploy/udev/99-loadcam.rules

blackbox:
  dir: /var/lib/loadcam/logs

security:                        # the ground gateway (loadcam-gateway.service, docs/security.md)
  keys_dir: /etc/loadcam/keys    # written by `loadcam keys --out DIR --vehicle quad1 --host <drone ip>`
  ground_listen: tls/0.0.0.0:7448
  ground_user: ground
  mtls: true
