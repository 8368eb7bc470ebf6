# Paper Fig. 8: move toward the pole, descend, orbit with lateral stick only, move toward the pole,
# ascend; r_z 2.0, 1 kg quadrotor, perfect perception (no depth noise, no dropouts). The pilot's
# sticks are deflections in [-1, 1] (forward, right, up, yaw); inspect: true = flight-mode switch at
# GUIDED and the inspect switch on. Full stick = control.max_horizontal_speed_m_s (2 m/s).
name: paper-sim
description: "paper Fig. 8: approach, descend, orbit (lateral stick only), approach, ascend"
duration_s: 72
scene: ../scenes/paper-sim.yaml
vehicle: {preset: paper_sim}          # 1 kg
start: {range_m: 9.0, azimuth_deg: -90.0, altitude_m: 6.0}   # west of the pole, facing it
control: {protection_radius_m: 2.0}
wind: {}
sensor: {noise: false, latency_s: 0.03}
pilot:
  kind: script
  segments:
    - {duration_s: 3, inspect: false, note: "hover in LOITER"}
    - {duration_s: 2, inspect: true, note: "switch to Inspect (GUIDED + inspect switch)"}
    - {duration_s: 14, forward: 1.0, note: "move toward the pole: S1 -> S2 -> S3, stops at r_z"}
    - {duration_s: 6, forward: 0.3, up: -0.6, note: "descend below the wires, still pressing in"}
    - {duration_s: 2, note: "sticks centred"}
    - {duration_s: 20, right: 0.5, note: "orbit: lateral stick only, yaw assist keeps the nose on"}
    - {duration_s: 2, note: "sticks centred"}
    - {duration_s: 10, forward: 1.0, note: "move toward the pole again (attenuated)"}
    - {duration_s: 5, up: 0.8, note: "ascend above the crossarm"}
    - {duration_s: 6, forward: -1.0, note: "retreat"}
    - {duration_s: 5, inspect: false, note: "back to LOITER"}
