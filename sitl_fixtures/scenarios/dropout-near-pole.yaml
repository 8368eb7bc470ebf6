# A burst of missed detections (0.8 s, shorter than control.detection_hold_s) while the pilot pushes
# full stick at the zone edge; the test suite flies it under barrier and asserts no breach > 0.1 m.
name: dropout-near-pole
description: "missed-detection burst at the zone edge with full stick"
duration_s: 24
scene: ../scenes/pole-crossarm-wires.yaml
vehicle: {preset: paper_sim}
start: {range_m: 7.0, azimuth_deg: -90.0, altitude_m: 3.0}
control: {protection_radius_m: 2.0}
sensor:
  latency_s: 0.05
  dropouts:
    - {start_s: 9.0, duration_s: 0.8}
    - {start_s: 14.0, duration_s: 0.8}
pilot:
  kind: script
  segments:
    - {duration_s: 1, inspect: false}
    - {duration_s: 1, inspect: true}
    - {duration_s: 18, forward: 1.0}
    - {duration_s: 4, forward: -1.0}
