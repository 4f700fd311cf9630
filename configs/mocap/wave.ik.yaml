# Effector map: the hands, feet and head of the puppet follow the capture's end sites, scaled to the
# puppet's proportions: each limb in two segments (hips -> limb root, limb root -> end), each scaled
# by the ratio of the puppet's chain length to the capture's.
mocap:
  rig: marionette
  mode: ik
  world_axes: [z, x, y]          # rig x <- BVH z (forward), rig y <- BVH x (left), rig z <- BVH y (up)
  anchor: {bvh: Hips, rig: base} # targets are taken relative to the hips, placed at the rig's base
  effectors:
    head: {bvh: Head/end, via: {bvh: Neck, rig: neck}}
    left_hand: {bvh: LeftHand/end, via: {bvh: LeftArm, rig: left_shoulder}}
    right_hand: {bvh: RightHand/end, via: {bvh: RightArm, rig: right_shoulder}}
    left_ankle: {bvh: LeftFoot, via: {bvh: LeftUpLeg, rig: left_hip}}     # any rig frame may be a target
    right_ankle: {bvh: RightFoot, via: {bvh: RightUpLeg, rig: right_hip}}
