# respilot hand description: Allegro left hand (16 DoF), the mirror image of allegro_right.
# allegro_left.urdf is allegro_right.urdf reflected across the palm's x-z plane (tools/make_allegro_left.py):
# the thumb and index sit toward -y, and the joint axes make the same q the mirror image of the right hand's
# pose. RobotHand mirrors the keypoints of a side: left hand (y negated) into the canonical right-looking palm
# frame, so every retargeter sees the right hand. Wonik's own left-hand description turns joints 0.0, 4.0 and
# 8.0 (the finger abductions) the other way: a driver negates those three (docs/hands.md).
schema: 1
name: allegro_left
urdf: allegro_left.urdf         # relative to this file
side: left
palm_frame: base_link           # +z toward the fingers, +x palm normal, +y toward the little finger (mirror image)
joints:                         # declared joint order of every configuration vector
  [joint_0.0, joint_1.0, joint_2.0, joint_3.0,       # index
   joint_4.0, joint_5.0, joint_6.0, joint_7.0,       # middle
   joint_8.0, joint_9.0, joint_10.0, joint_11.0,     # ring
   joint_12.0, joint_13.0, joint_14.0, joint_15.0]   # thumb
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
