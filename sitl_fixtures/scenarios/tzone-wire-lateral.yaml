# At the wires' height between the two wires, 3.5 m west of the pole, lateral stick (the orbit
# manoeuvre at crossarm height): the orbit would cross a wire. The vehicle starts inside the
# T-zone's wire box: motion across the wires is held and it is moved down out of the box, then
# the orbit goes on under the wires.
name: tzone-wire-lateral
description: "lateral stick at wire height between the wires: held across them, out downward"
duration_s: 22
scene: ../scenes/pole-crossarm-wires.yaml
vehicle: {preset: paper_sim}
start: {range_m: 3.5, azimuth_deg: -90.0, altitude_m: 4.35}
control: {protection_radius_m: 2.0}
sensor: {noise: false, latency_s: 0.03}
pilot:
  kind: script
  segments:
    - {duration_s: 2, inspect: false, note: "LOITER 1.5 m under the crossarm: it is in view"}
    - {duration_s: 1.5, up: 0.5, inspect: false, note: "climb in LOITER to the wires' height"}
    - {duration_s: 2.5, inspect: false}
    - {duration_s: 2, inspect: true, note: "Inspect at the wires' height"}
    - {duration_s: 10, right: 0.4, note: "lateral stick 0.4 (0.8 m/s)"}
    - {duration_s: 3}
