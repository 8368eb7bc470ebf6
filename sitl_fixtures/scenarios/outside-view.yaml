# Adversarial: the pole starts outside the cameras' +-30 deg view (nose 60 deg off); the pilot flies
# at it in earth axes at full speed and turns toward it with 70 % of the yaw stick (21 deg/s).
name: outside-view
description: "approach from outside the cameras' view, turning toward the pole"
duration_s: 40
scene: ../scenes/pole-crossarm-wires.yaml
vehicle: {preset: paper_sim}
start: {range_m: 8.0, azimuth_deg: 135.0, altitude_m: 3.0, yaw_off_deg: 60.0}
control: {protection_radius_m: 2.0}
wind: {turbulence_sigma_m_s: 0.3}
sensor: {latency_s: 0.06}
seed: 15
pilot: {kind: outside_view, yaw_stick: 0.7}
