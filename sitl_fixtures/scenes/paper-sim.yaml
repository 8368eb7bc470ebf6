# The paper's simulated flight (Fig. 8): pole with its crossarm centre at p_c(0, 0, 5), r_c 1.5,
# no wires (see pole-crossarm-wires.yaml for a scene with them).
# Heights are up from the ground (down = 0); the crossarm centre sits below_top_m under the top.
name: paper-sim
pole:
  base_ned_m: [0.0, 0.0, 0.0]
  radius_m: 0.2          # r_p (paper Section IV.A)
  height_m: 5.15         # crossarm centre at 5.0 m
crossarm:
  half_length_m: 1.5     # r_c
  yaw_deg: 0.0           # psi_c: the arm runs north-south, the wires east-west
  below_top_m: 0.15
wires: null             # the paper's simulated pole model: pole and crossarm (the law, like the
                         # paper's, protects only the cylinder about the pole, not wires)
ground: true
