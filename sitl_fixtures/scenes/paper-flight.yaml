# The paper's real flight (Fig. 9): a training pole, crossarm r_c 1.1.
name: paper-flight
pole:
  base_ned_m: [0.0, 0.0, 0.0]
  radius_m: 0.15
  height_m: 8.0
crossarm:
  half_length_m: 1.1     # r_c
  yaw_deg: 90.0          # the arm runs east-west, the wires north-south
  below_top_m: 0.15
wires:
  count: 3
  radius_m: 0.012
  length_m: 40.0
ground: true
