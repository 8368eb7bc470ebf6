# The orbit at crossarm height from beside the wire box (3 m north of the pole, across the wires):
# lateral stick orbits toward the wires; the box's bound stops the orbit at its side.
name: tzone-orbit-arm
description: "orbit at crossarm height toward the wires: stopped beside the box"
duration_s: 22
scene: ../scenes/pole-crossarm-wires.yaml
vehicle: {preset: paper_sim}
start: {range_m: 3.0, azimuth_deg: 0.0, altitude_m: 4.35}
control: {protection_radius_m: 2.0}
sensor: {noise: false, latency_s: 0.03}
pilot:
  kind: script
  segments:
    - {duration_s: 2, inspect: false, note: "LOITER 1.5 m under the crossarm: it is in view"}
    - {duration_s: 1.5, up: 0.5, inspect: false, note: "climb in LOITER to the wires' height"}
    - {duration_s: 2.5, inspect: false}
    - {duration_s: 2, inspect: true, note: "Inspect at the wires' height"}
    - {duration_s: 11, right: 0.5, note: "orbit right (toward the wires)"}
    - {duration_s: 2}
