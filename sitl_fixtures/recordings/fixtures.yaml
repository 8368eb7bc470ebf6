# The config the recordings in this directory were made with (docs/hardware.md, "Flight
# recordings"): the paper's rig binned 4 x 4 to 160 x 120 px (same field of view) at 15 Hz, so the
# files stay small. Remake them with:
#   companiond record --config sitl_fixtures/recordings/fixtures.yaml --source scene --seconds 2 \
#     --fast --out sitl_fixtures/recordings/scene-pass-160x120.db3
#   companiond record --config sitl_fixtures/recordings/fixtures.yaml --source synthetic \
#     --seconds 1 --fast --out sitl_fixtures/recordings/synthetic-160x120.db3
control:
  protection_radius_m: 2.0
mavlink:
  connection: "udpin:127.0.0.1:14550"
perception:
  cameras:
    - name: up
      serial: "sim000000001"     # stands in for a RealSense serial
      width: 160
      height: 120
      fx: 138.564                # 554.256 / 4
      fy: 141.359                # 565.437 / 4
      cx: 79.5                   # (319.5 + 0.5) / 4 - 0.5
      cy: 59.5
      mount_pitch_deg: 30.0
      position_body_m: [0.1, 0.0, -0.05]
    - name: down
      serial: "sim000000002"
      width: 160
      height: 120
      fx: 138.564
      fy: 141.359
      cx: 79.5
      cy: 59.5
      mount_pitch_deg: -30.0
      position_body_m: [0.1, 0.0, 0.05]
  detector:
    pixel_stride: 1              # every pixel of the small frames
service:
  camera_source:
    kind: scene
    path: sitl_fixtures/scenes/paper-sim.yaml
    rate_hz: 15.0
    seed: 7
