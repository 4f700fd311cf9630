# Joint-angle map: the generated humanoid clip (wave.bvh: cm, Y up, facing +Z) onto the marionette
# (x forward, y left, z up). Angles in degrees. See docs/puppeteering.md.
mocap:
  rig: marionette
  mode: angles
  world_axes: [z, x, y]          # rig x <- BVH z (forward), rig y <- BVH x (left), rig z <- BVH y (up)
  joints:
    base: {bvh: Hips}            # fixed: the frame the rest is measured from (hip turns stay out)
    waist: {bvh: Chest}          # Spine + Chest twist
    neck: {bvh: Head}            # Neck + Head
    left_shoulder:
      bvh: LeftArm
      reference: {Zrotation: -90}    # the capture's T-pose arm, hanging down = the puppet's neutral
    left_elbow: {bvh: LeftForeArm}
    left_wrist: {bvh: LeftHand}
    right_shoulder:
      bvh: RightArm
      reference: {Zrotation: 90}
    right_elbow: {bvh: RightForeArm}
    right_wrist: {bvh: RightHand}
    left_hip: {bvh: LeftUpLeg}
    left_knee: {bvh: LeftLeg}
    left_ankle: {bvh: LeftFoot}
    right_hip: {bvh: RightUpLeg}
    right_knee: {bvh: RightLeg}
    right_ankle: {bvh: RightFoot}
