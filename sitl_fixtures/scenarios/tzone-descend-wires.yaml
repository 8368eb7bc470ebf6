# Over a wire, 3 m west of the pole and 3 m above the crossarm, the pilot descends: the T-zone's
# box (h_z / 2 above the arm) bounds the descent above it.
name: tzone-descend-wires
description: "descend onto a wire from above: stopped over the box"
duration_s: 14
scene: ../scenes/pole-crossarm-wires.yaml
vehicle: {preset: paper_sim}
start: {ned_m: [1.35, -3.0, -8.85]}
control: {protection_radius_m: 2.0}
sensor: {noise: false, latency_s: 0.03}
pilot:
  kind: script
  segments:
    - {duration_s: 1, inspect: false}
    - {duration_s: 2, inspect: true, note: "Inspect over the wire"}
    - {duration_s: 9, up: -0.5, note: "descend at 0.5 m/s"}
    - {duration_s: 2}
