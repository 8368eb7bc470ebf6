# Along the wires outside the box: 3 m north of the pole line (across the wires), 1.5 m under the
# crossarm (where the up camera sees it: the box is placed), the pilot flies east past the pole in
# the earth frame. Nothing bounds that: the pilot flies (intent_delivered).
name: tzone-along-wires
description: "fly along the wires beside the box: passes"
duration_s: 18
scene: ../scenes/pole-crossarm-wires.yaml
vehicle: {preset: paper_sim}
start: {ned_m: [3.0, -5.0, -4.35]}
control: {protection_radius_m: 2.0}
sensor: {noise: false, latency_s: 0.03}
pilot:
  kind: script
  segments:
    - {duration_s: 1, inspect: false}
    - {duration_s: 2, inspect: true, note: "Inspect beside the box"}
    - {duration_s: 13, east: 0.4, note: "east along the wires at 0.8 m/s"}
    - {duration_s: 2}
