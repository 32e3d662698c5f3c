# respilot hand description: Allegro right hand (16 DoF, Wonik Robotics).
# Everything respilot needs to know about a robot hand beyond its URDF lives in a file like this one.
schema: 1
name: allegro_right
urdf: allegro_right.urdf        # relative to this file
side: right
palm_frame: base_link           # canonical palm frame: +z toward the fingers, +y toward the thumb, +x palm normal
joints:                         # declared joint order of every configuration vector
  [joint_0.0, joint_1.0, joint_2.0, joint_3.0,       # index
   joint_4.0, joint_5.0, joint_6.0, joint_7.0,       # middle
   joint_8.0, joint_9.0, joint_10.0, joint_11.0,     # ring
   joint_12.0, joint_13.0, joint_14.0, joint_15.0]   # thumb
# limits: optional {joint: [lower, upper]} narrowing the URDF's limits [rad]; the URDF's are used here.
fingers:                        # joints of each finger, base to tip (contiguous in the declared order)
  index: [joint_0.0, joint_1.0, joint_2.0, joint_3.0]
  middle: [joint_4.0, joint_5.0, joint_6.0, joint_7.0]
  ring: [joint_8.0, joint_9.0, joint_10.0, joint_11.0]
  thumb: [joint_12.0, joint_13.0, joint_14.0, joint_15.0]
tip_convention: sphere_centre   # tip frames sit at the centres of the 12 mm fingertip spheres
keypoints:                      # frame (+ optional offset in that frame, m) and the human keypoint it matches
  wrist: {frame: base_link, offset_m: [0.0, 0.0, -0.095], human: wrist}
  palm: {frame: base_link, human: middle_mcp}
  thumb_tip: {frame: link_15.0_tip, human: thumb_tip, finger: thumb}
  index_tip: {frame: link_3.0_tip, human: index_tip, finger: index}
  middle_tip: {frame: link_7.0_tip, human: middle_tip, finger: middle}
  ring_tip: {frame: link_11.0_tip, human: ring_tip, finger: ring}
