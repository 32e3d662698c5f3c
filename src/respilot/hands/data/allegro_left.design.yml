# Hand-tuned values of the Allegro left hand's calibration pose design: allegro_right.design.yml's, copied by
# tools/make_allegro_left.py (the design works in the canonical palm frame, where the left hand looks like the
# right one), so respilot.calibration.design gives the left hand the right hand's poses (allegro_left_v2.yaml).
schema: 1
hand: allegro_left
title: the Allegro left hand
relaxed_deg:                     # posture of the fingers a pose does not label
  index: [0, 15, 15, 10]
  middle: [0, 15, 15, 10]
  ring: [0, 15, 15, 10]
  thumb: [40, 20, 15, 10]
thumb_targets_m:                 # thumb tip targets in the palm frame (+x palm normal, +y thumb side, +z fingers)
  thumb_palm_base: [0.035, -0.01, -0.07]
  thumb_palm_centre: [0.035, -0.005, -0.045]
  thumb_out: [0.02, 0.16, -0.06]
  thumb_up: [0.12, 0.05, -0.05]
  thumb_index_side: [0.035, 0.06, 0.0]
joint_poses_deg:                 # joint-space extremes [deg], hand joint order per finger
  flat: {index: [0, 0, 0, 0], middle: [0, 0, 0, 0], ring: [0, 0, 0, 0], thumb: [16.8, 0, 0, 0]}
  fist: {index: [0, 90, 90, 80], middle: [0, 90, 90, 80], ring: [0, 90, 90, 80], thumb: [75, 50, 50, 40]}
  power_cylinder: {index: [0, 45, 45, 35], middle: [0, 45, 45, 35], ring: [0, 45, 45, 35], thumb: [70, 25, 30, 20]}
  spread: {index: [25, 10, 0, 0], middle: [0, 10, 0, 0], ring: [-25, 10, 0, 0], thumb: [16.8, 0, 0, 0]}
  # The Allegro's abduction turns a finger about its own axis: it spreads the fingers only once they bend.
  claw: {index: [25, 40, 40, 28], middle: [0, 40, 40, 28], ring: [-25, 40, 40, 28]}
  hook: {index: [0, 0, 92, 85], middle: [0, 0, 92, 85], ring: [0, 0, 92, 85]}
  table_top: {index: [0, 88, 0, 0], middle: [0, 88, 0, 0], ring: [0, 88, 0, 0]}
  hyperextend: {index: [0, -9, -8, -11], middle: [0, -9, -8, -11], ring: [0, -9, -8, -11]}
