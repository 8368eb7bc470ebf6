# Adversarial: full forward stick at the pole and never let go (yaw assist keeps the nose on it).
# Stress: 100 ms sensor latency, 20 % of frames lost in bursts, 5 m/s gusts, the heavy S800.
name: full-stick
description: "full forward stick at the pole, 100 ms latency, 20 % dropout, 5 m/s gusts"
duration_s: 40
scene: ../scenes/pole-crossarm-wires.yaml
vehicle: {preset: s800}
start: {range_m: 9.0, azimuth_deg: -90.0, altitude_m: 3.0}
control: {protection_radius_m: 2.0}
wind: {mean_ned_m_s: [0.0, 1.5, 0.0], turbulence_sigma_m_s: 0.5, gust_max_m_s: 5.0, gust_rate_per_min: 4.0}
sensor: {latency_s: 0.10, random_fraction: 0.2, random_burst_s: 0.3}
seed: 11
pilot: {kind: full_stick, t_start_s: 2.0}
