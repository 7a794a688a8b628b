# The paper's indoor-outdoor experiment (Congram and Barfoot, section V) in its proportions: a
# 350 m route of which 123 m run indoors, as the paper's 120 of 350 m. Open ground with a car park,
# through the south door of a warehouse hall (no GNSS, artificial light), up one aisle, a U-turn
# at its north end, down the other aisle and out of its second south door, then around the hall
# outside past a second car park. tools/experiment/run.sh's default route (its jigs: report.py);
# indoor_outdoor.yaml is the short one the HIL tests and the demo drive.
# World frame: x east, y north (UTM grid of the origin's zone), metres.
name: indoor_outdoor_paper
origin: {lat_deg: 43.7822, lon_deg: -79.4660, alt_m: 180.0}   # UTIAS, Toronto
start_utc_s: 1781884800   # 2026-06-19 16:00:00 UTC: 12:00 EDT, midday (the sun follows it)
route:
  start: {x: 10.0, y: 0.0, yaw_deg: 0.0}
  speed_mps: 0.8
  repeat_start_offset: {x: 0.0, y: 0.15, yaw_deg: 2.0}
  segments:
    - {line: 20}                              # east along the yard, the car park to the right
    - {arc: {radius: 8, angle_deg: 90}}       # turn north
    - {line: 56}                              # x = 38: in at the west door (y = 18), up the aisle
    - {arc: {radius: 10, angle_deg: -180}}    # the U-turn at the hall's north end (to y = 74)
    - {line: 56}                              # x = 58: down the east aisle, out at y = 18
    - {arc: {radius: 8, angle_deg: 90}}       # turn east
    - {line: 2}
    - {arc: {radius: 8, angle_deg: 90}}       # turn north
    - {line: 72}                              # x = 76: along the hall's east side, the car park
    - {arc: {radius: 8, angle_deg: 90}}       # turn west
    - {line: 40}                              # y = 88: past the hall's north side
    - {arc: {radius: 8, angle_deg: 90}}       # turn south
    - {line: 10}                              # x = 20, beside the hall's west side: ends at (20, 70)
world:
  seed: 17
  ground_albedo: 0.5
  indoor:
    - {area: {min: [30, 18], max: [66, 80]}, ceiling_m: 6.0}   # the hall
  boxes:
    # The hall: 0.3 m walls, two doors 3 m wide in the south wall at x = 38 and x = 58.
    - {center: [33.25, 18], size: [6.5, 0.3, 6.0], albedo: 0.55}
    - {center: [48, 18], size: [17, 0.3, 6.0], albedo: 0.55}
    - {center: [62.75, 18], size: [6.5, 0.3, 6.0], albedo: 0.55}
    - {center: [48, 80], size: [36, 0.3, 6.0], albedo: 0.6}
    - {center: [30, 49], size: [0.3, 62, 6.0], albedo: 0.6}
    - {center: [66, 49], size: [0.3, 62, 6.0], albedo: 0.55}
    # Inside: the two shelf rows between the aisles, shelves along the walls, pillars.
    - {center: [45, 43], size: [1.2, 38, 3.0], albedo: 0.5}
    - {center: [51, 43], size: [1.2, 38, 2.6], albedo: 0.45}
    - {center: [31.5, 32], size: [1.0, 16, 2.2], albedo: 0.5}
    - {center: [31.5, 58], size: [1.0, 20, 2.5], albedo: 0.55}
    - {center: [64.5, 36], size: [1.0, 24, 2.0], albedo: 0.5}
    - {center: [64.5, 66], size: [1.0, 12, 2.4], albedo: 0.45}
    - {center: [34, 45], size: [0.4, 0.4, 6.0], albedo: 0.6}
    - {center: [62, 45], size: [0.4, 0.4, 6.0], albedo: 0.6}
    - {center: [48, 78], size: [2.4, 1.0, 0.75], albedo: 0.6}         # a desk at the north wall
    # Inside, what moves: pallets and crates in the aisles' edges, chairs at the desk, bins.
    - {center: [41.5, 28], size: [1.2, 1.0, 1.0], yaw_deg: 10, albedo: 0.5, movable: crate}
    - {center: [41.5, 52], size: [1.2, 0.8, 1.4], albedo: 0.45, movable: crate}
    - {center: [34.5, 24], size: [1.0, 1.2, 0.8], yaw_deg: -20, albedo: 0.55, movable: crate}
    - {center: [54.5, 34], size: [1.2, 1.0, 1.2], yaw_deg: 5, albedo: 0.5, movable: crate}
    - {center: [61.5, 56], size: [1.0, 1.0, 1.0], yaw_deg: 30, albedo: 0.6, movable: crate}
    - {center: [46.5, 77.2], size: [0.5, 0.5, 0.9], albedo: 0.4, movable: chair}
    - {center: [49.6, 77.0], size: [0.5, 0.5, 0.9], yaw_deg: 25, albedo: 0.45, movable: chair}
    - {center: [54.5, 22], size: [0.7, 0.7, 1.1], albedo: 0.6, movable: bin}
    # Outside: buildings, sheds, posts.
    - {center: [0, -10], size: [6, 6, 4], albedo: 0.5}
    - {center: [20, -14], size: [22, 0.3, 1.5], albedo: 0.55}          # the car park's fence
    - {center: [28, 6], size: [0.3, 0.3, 2.5], albedo: 0.6}
    - {center: [14, 30], size: [8, 12, 5], albedo: 0.45}
    - {center: [100, 40], size: [12, 30, 10], albedo: 0.5}
    - {center: [50, 100], size: [30, 8, 8], albedo: 0.55}
    - {center: [84, 96], size: [6, 6, 4], albedo: 0.5}
    - {center: [88, -6], size: [10, 6, 6], albedo: 0.45}
    - {center: [10, 92], size: [4, 8, 3], albedo: 0.5}
    - {center: [72, 84], size: [0.3, 0.3, 3.0], albedo: 0.6}
    # Outside, what moves: the cars of two car parks, bins at the doors, crates.
    - {center: [14, -7], size: [4.5, 1.9, 1.5], yaw_deg: 90, albedo: 0.35, movable: car}
    - {center: [17, -7], size: [4.5, 1.9, 1.4], yaw_deg: 90, albedo: 0.7, movable: car}
    - {center: [23, -7], size: [4.5, 1.9, 1.6], yaw_deg: 90, albedo: 0.5, movable: car}
    - {center: [26, -7], size: [4.5, 1.9, 1.5], yaw_deg: 90, albedo: 0.25, movable: car}
    - {center: [83, 22], size: [4.5, 1.9, 1.5], albedo: 0.6, movable: car}
    - {center: [83, 28], size: [4.5, 1.9, 1.4], albedo: 0.3, movable: car}
    - {center: [83, 46], size: [4.5, 1.9, 1.6], albedo: 0.55, movable: car}
    - {center: [83, 55], size: [4.5, 1.9, 1.5], albedo: 0.4, movable: car}
    - {center: [34, 13], size: [0.8, 0.8, 1.2], albedo: 0.5, movable: bin}
    - {center: [62, 13], size: [0.8, 0.8, 1.2], albedo: 0.6, movable: bin}
    - {center: [52, 92.5], size: [0.7, 0.7, 1.1], albedo: 0.55, movable: bin}
    - {center: [70, 40], size: [1.2, 1.2, 1.0], yaw_deg: 15, albedo: 0.5, movable: crate}
    - {center: [24, 78], size: [1.0, 1.5, 1.0], albedo: 0.45, movable: crate}
lighting:
  outdoor: [[0, 1.0], [480, 0.9]]   # factor over run time; --lighting-scale 0.1 is night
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
