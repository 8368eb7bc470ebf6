# Paper Fig. 9: the S800 (4.62 kg) starts near the pole, two attempts to get as close as possible,
# then retreats; r_z 3, r_c 1.1; RealSense-like noise and missed detections (dropout bursts at
# t ~ 20 s and ~ 40 s, when the paper's flight breached its zone).
name: paper-flight
description: "paper Fig. 9: start near, two close approaches with missed detections, retreat"
duration_s: 62
scene: ../scenes/paper-flight.yaml
vehicle: {preset: s800}               # 4.62 kg
start: {range_m: 3.7, azimuth_deg: 180.0, altitude_m: 5.0}  # in the 4 m depth range
control: {protection_radius_m: 3.0}
wind: {mean_ned_m_s: [0.0, 1.0, 0.0], turbulence_sigma_m_s: 0.3}
sensor:
  noise: true
  latency_s: 0.05
  dropouts:
    - {start_s: 18.0, duration_s: 1.5}
    - {start_s: 39.0, duration_s: 1.5}
pilot:
  kind: script
  segments:
    - {duration_s: 2, inspect: false, note: "hover in LOITER near the pole"}
    - {duration_s: 3, inspect: true, note: "Inspect: the pole is seen at once, yaw assist"}
    - {duration_s: 14, forward: 1.0, note: "first attempt: as close as possible"}
    - {duration_s: 3, forward: -0.25, note: "back off 1.5 m, the pole kept in view"}
    - {duration_s: 5}
    - {duration_s: 14, forward: 1.0, right: 0.2, note: "second attempt"}
    - {duration_s: 3}
    - {duration_s: 14, forward: -1.0, note: "retreat"}
    - {duration_s: 4, inspect: false, note: "back to LOITER"}
