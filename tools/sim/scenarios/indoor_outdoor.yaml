# The paper's indoor-outdoor experiment (Congram and Barfoot, section V), scaled down to one
# ~186 m route: open ground, a 30 m indoor section through a building (no GNSS, artificial
# light), and back outside around a loop. Teach at 0.8 m/s with the autopilot; repeat with relazy.
# World frame: x east, y north (UTM grid of the origin's zone), metres.
name: indoor_outdoor
origin: {lat_deg: 43.7822, lon_deg: -79.4660, alt_m: 180.0}   # UTIAS, Toronto
start_utc_s: 1781884800   # 2026-06-19 16:00:00 UTC: 12:00 EDT, midday (the sun follows it)
route:
  start: {x: 0.0, y: 0.0, yaw_deg: 0.0}
  speed_mps: 0.8
  repeat_start_offset: {x: 0.0, y: 0.15, yaw_deg: 2.0}
  segments:
    - {line: 30}                              # east along the open yard
    - {arc: {radius: 8, angle_deg: 90}}       # turn north
    - {line: 50}                              # x = 38: through the building (y 18..48)
    - {arc: {radius: 8, angle_deg: 90}}       # turn west
    - {line: 22}
    - {arc: {radius: 8, angle_deg: 90}}       # turn south
    - {line: 46}                              # x = 0, ends at (0, 12)
world:
  seed: 7
  ground_albedo: 0.5
  indoor:
    - {area: {min: [30, 18], max: [46, 48]}, ceiling_m: 4.0}
  boxes:
    # The building: 0.3 m walls, doors 3 m wide where the route crosses y = 18 and y = 48.
    - {center: [33.25, 18], size: [6.5, 0.3, 4.0], albedo: 0.55}
    - {center: [42.75, 18], size: [6.5, 0.3, 4.0], albedo: 0.55}
    - {center: [33.25, 48], size: [6.5, 0.3, 4.0], albedo: 0.55}
    - {center: [42.75, 48], size: [6.5, 0.3, 4.0], albedo: 0.55}
    - {center: [30, 33], size: [0.3, 30, 4.0], albedo: 0.6}
    - {center: [46, 33], size: [0.3, 30, 4.0], albedo: 0.6}
    # Inside: shelves and crates.
    - {center: [33.0, 25], size: [1.0, 4.0, 2.0], albedo: 0.5}
    - {center: [43.0, 30], size: [1.0, 5.0, 2.2], albedo: 0.45}
    - {center: [33.0, 38], size: [1.0, 6.0, 1.8], albedo: 0.5}
    - {center: [43.0, 42], size: [1.0, 4.0, 2.0], albedo: 0.55}
    - {center: [35.3, 33], size: [0.6, 0.6, 1.0], yaw_deg: 20, albedo: 0.4, movable: chair}
    - {center: [40.8, 22], size: [0.8, 0.8, 0.9], yaw_deg: -15, albedo: 0.6, movable: bin}
    # Outside: buildings, sheds, crates and posts around the loop.
    - {center: [19, 33], size: [10, 14, 6], albedo: 0.5}
    - {center: [15, -12], size: [12, 8, 8], albedo: 0.45}
    - {center: [50, -8], size: [10, 6, 6], albedo: 0.55}
    - {center: [60, 35], size: [8, 20, 10], albedo: 0.5}
    - {center: [10, -4], size: [1, 1, 1.5], albedo: 0.6, movable: bin}
    - {center: [22, 4.5], size: [2, 1, 1], yaw_deg: 10, albedo: 0.5, movable: crate}
    - {center: [42, -5], size: [3, 3, 3], albedo: 0.45}
    - {center: [44, 10], size: [1.5, 1.5, 2], yaw_deg: 30, albedo: 0.6, movable: crate}
    - {center: [32, 58], size: [1, 1, 2.5], albedo: 0.5}
    - {center: [43, 62], size: [2, 2, 2], yaw_deg: 15, albedo: 0.55}
    - {center: [25, 71], size: [6, 3, 4], albedo: 0.5}
    - {center: [10, 61], size: [1, 3, 1.2], albedo: 0.6}
    - {center: [-5, 50], size: [2, 6, 3], albedo: 0.45}
    - {center: [-4, 30], size: [1, 1, 2], albedo: 0.55}
    - {center: [5, 20], size: [1.2, 1.2, 1], yaw_deg: 40, albedo: 0.5, movable: crate}
    - {center: [-6, 10], size: [4, 4, 5], albedo: 0.5}
    - {center: [15, 70.5], size: [1, 1, 1], albedo: 0.6, movable: bin}
    - {center: [-3, 66], size: [2, 2, 2.5], yaw_deg: 25, albedo: 0.5}
lighting:
  outdoor: [[0, 1.0], [300, 0.9]]   # factor over run time; --lighting-scale 0.1 is night
  indoor: 0.6
plant:
  rate_hz: 200
  track_width_m: 0.55
  yaw_slip: 0.9
  lateral_creep: 0.02
drives:   # as config/sim.yaml: node 1 left, node 2 right (mirrored)
  left_node: 1
  right_node: 2
  right_inverted: true
  gear_ratio: 20.0
  wheel_radius_m: 0.165
  velocity_units_per_rps: 4096.0   # config/sim.yaml: counts/s per motor rev/s
gnss:
  rate_hz: 10
  # The antenna ahead of the axle and to the right, as on the paper's robot (receiver at the
  # front): a heading error moves the reported position. config/sim.yaml T_vehicle_antenna.
  lever_arm: [0.35, -0.15, 1.0]
  baud: 115200                  # config/sim.yaml gnss.baud: an epoch's burst takes ~25 ms
  latency_min_s: 0.03           # epoch reaches the pty 30-150 ms after its time tag
  latency_scale_s: 0.03
  latency_max_s: 0.15
  sigma_fixed_m: 0.015
  sigma_float_m: 0.03           # white noise in float, on top of the wandering float bias
  float_bias_sigma_m: 0.12      # RTK float: decimetre bias, redrawn at each fixed -> float
  float_bias_tau_s: 30
  float_rate_per_s: 0.01
  float_duration_s: 4
  refix_time_s: 35              # float after leaving the building: ~28 m at 0.8 m/s
  wrong_fix_prob: 0.03          # per float -> fixed: a wrong fix, reported fixed
  wrong_fix_m: 0.25
  wrong_fix_duration_s: 40
  outlier_prob: 0.003
  outage_rate_per_s: 0.005      # trees, passing vehicles: ~1 outage in 3 minutes outdoors
  outage_duration_s: 3
  sigma_optimism: 1.5           # true rms / GST sigma: fixed, float, extra next to walls
  sigma_optimism_float: 2.5
  sigma_optimism_walls: 2.0
  multipath_m: 0.12             # of the place: the same every run
  building_multipath_m: 0.35
  building_range_m: 6.0
  multipath_sky_m: 0.02         # of the satellite geometry: changes with the run's UTC time
  building_multipath_sky_m: 0.04
camera:
  width: 640
  height: 480
  fx: 400
  baseline_m: 0.24
  rate_hz: 10
  T_vehicle_camera: {xyz: [0.4, 0.06, 0.8], rpy_deg: [-90, 0, -90]}   # config/sim.yaml
  # LED headlights below the camera, on in every run (as the paper's): at night they light the
  # ground a few metres ahead and nearby objects, falling off with distance.
  headlight_xyz: [0.45, 0.0, 0.5]
  headlight_pitch_deg: 10
  headlight_intensity: 4.0
  headlight_beam_deg: 30
  relief: 0.8   # the grain the light picks out: sun and headlights light it differently
