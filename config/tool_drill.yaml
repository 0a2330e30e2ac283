# Default tool: a drill spindle on a 6-axis FT sensor on the UR5e flange (tool0),
# the paper's set-up (section VI, Fig. 16): Robotous RFT76-HA01 sensor, a drill
# assembly with its own spindle motor, a 5.5 mm two-flute twist drill, ABS plate.
#
# Payload numbers (tool0 frame: z out of the flange; about the CoM, tool0 axes):
#   RFT76-HA01 sensor     ~0.12 kg  (76 mm dia x 26 mm aluminium body)
#   adapter plates        ~0.18 kg  (two 6 mm aluminium plates + bolts)
#   spindle + collet      ~0.90 kg  (52 mm dia x 150 mm DC/BLDC ER11 spindle, the
#                                    usual class for light machining on a UR5e)
#   total                  1.20 kg  (UR5e rated payload 5 kg: well inside)
# CoM: on the tool axis, 0.085 m from the flange (sensor + plates sit at
# 0-0.04 m, the spindle body at 0.04-0.19 m and dominates).
# Inertia: a solid cylinder of radius 0.030 m and length 0.17 m of 1.2 kg:
#   Izz = m r^2 / 2 = 5.4e-4 kg m^2; Ixx = Iyy = m (3 r^2 + L^2) / 12 = 3.16e-3 kg m^2.
# TCP (drill tip): 0.026 (sensor) + 0.012 (plates) + 0.150 (spindle) + 0.022
# (collet + drill stick-out) = 0.210 m along tool0 z.
name: drill_5p5_rft76
payload:
  mass: 1.2                         # kg
  com: [0.0, 0.0, 0.085]            # m, in tool0
  inertia: [3.16e-3, 3.16e-3, 5.4e-4]  # kg m^2, principal, about the CoM, tool0 axes
tcp: [0.0, 0.0, 0.210]              # m, tool0 -> drill tip (TCP axes = tool0 axes)
cutter:
  diameter: 0.0055                  # m, the paper's 5.5 mm drill
  teeth: 2                          # two-flute twist drill
  chip_radius: null                 # null: D/4, the lip centroid (DESIGN §2)
  tip_length: 0.00165               # m, 118 deg point: (D/2) / tan(59 deg)
process:
  task: drilling
  rpm: 1200.0
  feed_rate: 0.0004                 # m/s (0.4 mm/s, the paper's optimum)
workpiece:
  material: ABS
  thickness: 0.010                  # m, the paper's 10 mm ABS plate
sensor:
  name: Robotous RFT76-HA01
  force_range: 300.0                # N, per axis
  torque_range: 10.0                # N m, per axis
# A pose over the table with the drill pointing down (elbow up, wrist down):
# TCP at about (0.49, 0.13, 0.20) m in base_link.
home_q: [0.0, -1.7, 1.9, -1.77, -1.5707963267948966, 0.0]
# Environment defaults for predictions when no estimate is given (ABS, 1200 rpm,
# 0.4 mm/s): a 5.5 mm two-flute drill in ABS sees ~15 N thrust and ~0.03 N m
# torque at full engagement (mechanistic drilling data for ABS/polymers scale as
# ~ k d f; the paper's 300 N sensor was far from saturation). With eqs 9 and 14:
#   M* = 15 N x 0.025 s / 0.1728 m/s  = 2.17 kg
#   I* = 0.03 N m x 0.025 s / 125.66 rad/s = 5.97e-6 kg m^2
environment:
  effective_mass: 2.17              # kg
  effective_inertia: 5.97e-6        # kg m^2
