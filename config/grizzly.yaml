# relazy on a Clearpath Grizzly-class skid-steer robot with a Bumblebee XB3 and a NovAtel SMART6-L
# (the paper's platform). Adjust node ids, gear ratio and extrinsics to your robot.
robot:
  name: grizzly
  T_vehicle_camera: {xyz: [0.85, 0.12, 1.25], rpy_deg: [-105, 0, -90]}  # pitched 15 deg down
  T_vehicle_antenna: {xyz: [-0.30, 0.0, 1.45], rpy_deg: [0, 0, 0]}
camera:
  source: v4l2:/dev/video0
  calibration: /etc/relazy/xb3-calibration.yaml
  pool_frames: 8
  max_features: 2000
gnss:
  device: /dev/ttyUSB0
  baud: 115200
  min_fix: rtk_float
  window_width_m: 1.0
  # odometry: the fixes aligned to the odometry-predicted antenna track (pose at the keyframe, no
  # lag on curves); constant_velocity: the paper's regression (eqs. 3-5), for comparison.
  window_model: odometry
  # Sigma floor of the GNSS term, only what the windows' own fit covariance cannot see: the
  # teach-day vs repeat-day multipath and receiver drift (x, y m; roll, pitch, yaw deg; z, roll,
  # pitch a weak planar prior), counted once per floor_correlation_m of path. Derived from an RTK
  # receiver's numbers in estimator/gnss/gnss_cost.hpp; the code's default.
  sigma: [0.033, 0.033, 1.0, 10.0, 10.0, 0.6]
  floor_correlation_m: 12
  # Fixes below RTK fixed (float, DGPS, single): their sigma is a slowly wandering bias, not noise
  # a 1 m window averages away, and the windows of 60 s of driving share it (the code's default;
  # longer is the cautious side, 0 treats them as white noise like RTK fixed).
  bias_correlation_s: 60
can:
  bus: socketcan:can0
  drives:
    - {node_id: 1, side: left}
    - {node_id: 2, side: right, inverted: true}
  period_ms: 20
  heartbeat_ms: 100
  drive_heartbeat_ms: 100
  gear_ratio: 50.0
  wheel_radius_m: 0.33
  velocity_units_per_rps: 1.0   # 0x60FF/0x606C units per motor rev/s: set from the drive manual (e.g. encoder counts per rev)
  track_width_m: 1.2   # effective (slip-inclusive) track width, calibrate on site
  profile_accel_mps2: 2.0        # drives' own ramps (0x6083/0x6084), a backstop above relazy's
  profile_decel_mps2: 4.0
  feedback_timeout_ms: 200       # enabled drive without velocity feedback (TPDO) this long: stop
  max_send_failures: 10          # CAN frames failing in a row: stop
  max_rx_frames_per_cycle: 64    # frames handled per motor cycle; 25 cycles at it in a row: stop
  flood_cycles: 25
tracker:
  max_speed_mps: 1.0
  max_accel_mps2: 0.4
  max_lateral_error_m: 0.5
safety:
  # max_speed x estimate_timeout + the distance to stop at stop_decel must stay within this.
  max_blind_distance_m: 2.0
  estimate_timeout_s: 0.5
  max_position_sigma_m: 0.5
  camera_freeze_frames: 10     # repeated frames (same time / same pixels while moving): stop
  slip_window_s: 2.0           # VO vs wheel distance compared over this window ...
  max_slip_m: 0.5              # ... stop beyond max(max_slip_m, max_slip_fraction x wheel distance)
  max_slip_fraction: 0.5
  stop_decel_mps2: 1.0
  deadman_device: /dev/input/js0   # held to drive, teach and repeat (here: the joystick's own)
  deadman_button: 4
joystick:
  device: /dev/input/js0   # teach: the sticks drive while deadman_button is held
  axis_forward: 1
  axis_turn: 0
  deadman_button: 4
  max_speed_mps: 0.8
  max_omega_rps: 0.8
  deadzone: 0.05
map:
  path: /var/lib/relazy/map.db
  cache_vertices: 64
  # Repeat: a robot standing still while not localized (vision fails at the start in the dark,
  # or it stopped for sigma) makes a keyframe this often so the GNSS fixes or the view it has can
  # localize it; the motion rules alone would never give one. 0: off.
  keyframe_standing_s: 1.0
  # Repeat: a frame waits at most this long, in all, for teach vertices the map I/O thread has not
  # read yet; a vertex still missing is a miss (counted, recorded) and the keyframe localizes
  # against the cached ones. 0..50.
  read_deadline_ms: 5
dead_reckoning:
  # VO lost: wheel odometry with a slip model, sigma per sqrt(metre) and sqrt(radian turned),
  # zero growth at a standstill. Calibrate on the site's ground: drive 20-30 m lost (lens cap)
  # and compare the dead-reckoned pose with RTK; grass and gravel slip more than paving.
  sigma_longitudinal_m_per_sqrt_m: 0.03
  sigma_lateral_m_per_sqrt_m: 0.01
  sigma_vertical_m_per_sqrt_m: 0.01
  sigma_yaw_rad_per_sqrt_rad: 0.05     # skid-steer yaw slip while turning (4-wheel skid: large)
  sigma_yaw_rad_per_sqrt_m: 0.002      # heading picked up driving straight
  sigma_tilt_rad_per_sqrt_m: 0.003     # uneven ground
  no_wheels_sigma_translation_m_per_sqrt_s: 0.5   # no wheel odometry: per sqrt(second)
  no_wheels_sigma_rotation_rad_per_sqrt_s: 0.1
  # Refined online from every 2 m where VO tracked while the wheels drove (the sigmas above
  # count as 10 such stretches); relazy run prints the variance scales it found.
  refine_online: true
  refine_stretch_m: 2.0
  refine_prior_stretches: 10
  # Teach stores the refined model in the map; a repeat starts from it, as at most 25 stretches.
  refine_carry_stretches: 25
localization:
  # lazy: relazy, vision and lazy GNSS. The paper's baselines, for comparison on the same route
  # (tools/experiment/run.sh): vo_only (no localization), gnss_only (no vision against the map),
  # global_filter (one EKF over the UTM pose, as robot_localization + navsat_transform would).
  method: lazy
  # Vision matches the live keyframe against the landmarks of the nearest teach vertex and
  # window_vertices neighbours either side (0-3), brought into its frame through the teach edges:
  # near a vertex boundary the live view shares landmarks with the next vertex, not only the
  # nearest. At most max_window_landmarks (m's own first, then the nearest neighbours); matching
  # time grows with it.
  window_vertices: 1
  max_window_landmarks: 4000
  # A live camera's frame: once this long has passed since its processing began, its solves
  # (VO pose refinement, window bundle adjustment, the localizer) stop after their current
  # iteration, keeping their best iterate; cuts are counted (`frame budget` in the statistics)
  # and recorded, so a replay reproduces them. About one camera period: a frame that takes
  # longer makes the next one wait. 0: no deadline.
  frame_budget_ms: 100
runtime:
  mlockall: true
  control_socket: /run/relazy/control.sock   # relazy ctl; /run/relazy is the unit's RuntimeDirectory
  log_dir: /var/log/relazy   # every run records its inputs for relazy replay (~9 MB/s at 10 Hz 1226x370)
  log_max_mb: 8192           # one run stops recording at 8 GB
  log_dir_max_mb: 65536      # the oldest logs are deleted to keep /var/log/relazy under 64 GB
  threads:
    camera: {priority: 40, cpu: 1}
    gnss: {priority: 45, cpu: 0}
    localization: {priority: 30, cpu: 1}
    motor: {priority: 80, cpu: 0}
