# Mechanistic chip-load coefficients for synthetic runs (sim node, bag making).
#
# Per tooth passing the cutting edges remove a chip of thickness h = v_f * dt_c
# (feed per tooth, eq 15: dt_c = (2 pi / n) / omega). At full engagement the
# force / torque that form it are an edge (ploughing) term plus a cutting term
# proportional to h (the classical linear mechanistic model, e.g. Altintas,
# "Manufacturing Automation", ch. 2 and 3):
#     F = F_edge + K_F * h        T = T_edge + K_T * h
# F is the thrust along the tool axis (drilling) or the feed force along the
# feed (milling); T the torque about the spindle axis. Partial engagement
# (drill tip entering / breaking through, cutter entering / leaving) scales both.
#
# ABS, 5.5 mm two-flute HSS drill (118 deg), the paper's drilling set-up:
#   lip length b ~ D/2 = 2.75 mm per lip, two lips; specific thrust pressure
#   k_tc = K_F / (2 b) ~ 240 MPa and tangential k_cc = K_T / (2 b r_c) ~ 290 MPa
#   at these few-micron chips (size effect: ABS's bulk ~70 MPa rises steeply
#   below ~20 um), edge forces ~0.5 N/mm of lip. At 1200 rpm, 0.2-0.8 mm/s
#   (h = 5-20 um): thrust 9.5-29 N, torque 0.017-0.050 N m — the magnitudes
#   reported for small drills in ABS/polymers, far inside the RFT76's
#   300 N / 10 N m (the paper saw no saturation).
# ABS, 40 mm 100-tooth slitting cutter (the paper's milling set-up), slot 12 mm
#   deep: h = v_f * 0.5 ms = 0.2-0.7 um at 0.4-1.4 mm/s, so the edge term
#   dominates: feed force 9-21.5 N, torque 0.18-0.43 N m.
ABS:
  drilling:
    force_edge: 3.0          # N
    force_cutting: 1.3e6     # N per m of chip thickness
    torque_edge: 0.006       # N m
    torque_cutting: 2.2e3    # N m per m of chip thickness
    radial_ratio: 0.0        # drilling: lateral forces of the two lips cancel
  milling:
    force_edge: 4.0
    force_cutting: 2.5e7
    torque_edge: 0.08
    torque_cutting: 5.0e5
    radial_ratio: 0.3        # normal (radial) force / feed force
