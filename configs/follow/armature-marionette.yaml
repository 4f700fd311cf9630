# The input armature (configs/follow/armature.yaml) drives the marionette's waist, head and right arm.
# follower value = offset + scale * leader value; offsets in degrees. Undriven DoFs hold the rest pose.
follow:
  leader: armature
  follower: marionette
  joints:
    waist: {leader: waist, scale: 0.5}                 # the armature's waist turns twice as far
    neck.yaw: head.yaw
    neck.pitch: {leader: head.pitch, scale: 0.66}      # +-60 on the armature -> +-40 on the puppet
    right_shoulder.pitch: shoulder.pitch
    right_shoulder.roll: shoulder.roll
    right_elbow: {leader: elbow, scale: 0.9}
