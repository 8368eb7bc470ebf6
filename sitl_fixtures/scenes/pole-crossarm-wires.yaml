# The paper's analysis geometry (Section IV.A): pole h_p 6 m, r_p 0.2 m, crossarm r_c 1.5 m on top,
# two wires across it. The adversarial scenarios fly below the wires (the law protects the
# cylinder about the pole; the wires' box of the protection zone is not part of the controller).
name: pole-crossarm-wires
pole:
  base_ned_m: [0.0, 0.0, 0.0]
  radius_m: 0.2
  height_m: 6.0
crossarm:
  half_length_m: 1.5
  yaw_deg: 0.0
  below_top_m: 0.15
wires:
  count: 2
  radius_m: 0.012
  length_m: 40.0
ground: true
