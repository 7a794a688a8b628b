# A second route for tools/experiment, so nothing is tuned to indoor_outdoor.yaml: another
# hemisphere (Sydney: UTM zone 56 south), right turns, a tighter radius, a U-turn, and an
# underpass (8 m without sky, float and wall multipath along the road beside it).
# World frame: x east, y north (UTM grid of the origin's zone), metres. ~115 m of route.
name: underpass_south
origin: {lat_deg: -33.8888, lon_deg: 151.1872, alt_m: 30.0}   # University of Sydney
start_utc_s: 1773972000   # 2026-03-20 02:00:00 UTC: 13:00 local (AEDT), midday
route:
  start: {x: 0.0, y: 0.0, yaw_deg: 0.0}
  speed_mps: 0.8
  repeat_start_offset: {x: 0.0, y: -0.12, yaw_deg: -2.0}
  segments:
    - {line: 25}                              # east along y = 0
    - {arc: {radius: 6, angle_deg: -90}}      # right, to the south
    - {line: 20}                              # x = 31: through the underpass (y -10..-18)
    - {arc: {radius: 4, angle_deg: -90}}      # right, to the west
    - {line: 15}                              # y = -30, to x = 12
    - {arc: {radius: 3, angle_deg: -180}}     # the U-turn (right), back east along y = -24
    - {line: 8}
    - {arc: {radius: 5, angle_deg: 90}}       # left, to the north
    - {line: 14}                              # x = 25, beside the underpass, ends at (25, -5)
world:
  seed: 21
  ground_albedo: 0.45
  indoor:
    - {area: {min: [27, -18], max: [35, -10]}, ceiling_m: 4.5}   # the underpass deck
  boxes:
    # The underpass: its two side walls (the deck is the indoor region's ceiling).
    - {center: [27.0, -14], size: [0.4, 8, 4.5], albedo: 0.5}
    - {center: [35.0, -14], size: [0.4, 8, 4.5], albedo: 0.5}
    # Around the route: buildings, sheds, crates, posts.
    - {center: [10, 6], size: [8, 4, 5], albedo: 0.5}
    - {center: [-5, -4], size: [2, 2, 2], albedo: 0.55, movable: crate}
    - {center: [20, 4], size: [1, 1, 1.5], albedo: 0.6, movable: bin}
    - {center: [30, 6], size: [6, 2, 3], yaw_deg: 10, albedo: 0.45}
    - {center: [39, -5], size: [4, 6, 6], albedo: 0.5}
    - {center: [39, -23], size: [3, 3, 3], yaw_deg: 20, albedo: 0.55, movable: crate}
    - {center: [20, -36], size: [10, 3, 4], albedo: 0.45}
    - {center: [30, -40], size: [2, 2, 3], albedo: 0.6}
    - {center: [4, -27], size: [2, 4, 2.5], albedo: 0.5}
    - {center: [16, -27], size: [1.2, 1.2, 1], yaw_deg: 35, albedo: 0.6, movable: bin}
    - {center: [18, -12], size: [3, 3, 2], albedo: 0.5, movable: crate}
    - {center: [12, -16], size: [2, 2, 4], albedo: 0.45}
    - {center: [-2, -20], size: [1, 6, 2], albedo: 0.55}
lighting:
  outdoor: [[0, 1.0], [200, 0.9]]
  indoor: 0.4   # the underpass: daylight from its ends, dimmer than the open
drives:   # as config/sim.yaml: node 1 left, node 2 right (mirrored)
  left_node: 1
  right_node: 2
  right_inverted: true
  gear_ratio: 20.0
  wheel_radius_m: 0.165
  velocity_units_per_rps: 4096.0   # config/sim.yaml: counts/s per motor rev/s
gnss:
  rate_hz: 10
  lever_arm: [0.35, -0.15, 1.0]   # config/sim.yaml T_vehicle_antenna
  building_range_m: 5.0           # float this close to the underpass
camera:
  T_vehicle_camera: {xyz: [0.4, 0.06, 0.8], rpy_deg: [-90, 0, -90]}   # config/sim.yaml
