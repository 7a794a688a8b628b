# relazy on the KITTI odometry car (README "Recording and replay"): stereo from a KITTI sequence
# folder, no GNSS, no drives (run with --no-drive). camera.source is relative to where relazy runs:
# from the repository root it is the shared data's seq06 excerpt; point it at any KITTI odometry
# sequence folder (image_0/, image_1/, calib.txt, times.txt).
robot:
  name: kitti
  # The left camera 1.65 m above the ground looking forward (vehicle x forward, y left, z up).
  T_vehicle_camera: {xyz: [0.0, 0.0, 1.65], rpy_deg: [-90, 0, -90]}
camera:
  source: kitti:../shared/data/kitti/seq06_0-50
  pool_frames: 8
  max_features: 1500
gnss:
  enabled: false
