# A second marionette, torque off, moved by hand, drives the first one joint for joint.
follow:
  leader: marionette
  follower: marionette
  joints:
    waist: waist
    neck.yaw: neck.yaw
    neck.pitch: neck.pitch
    neck.roll: neck.roll
    left_shoulder.pitch: left_shoulder.pitch
    left_shoulder.roll: left_shoulder.roll
    left_shoulder.yaw: left_shoulder.yaw
    left_elbow: left_elbow
    left_wrist.flex: left_wrist.flex
    left_wrist.dev: left_wrist.dev
    right_shoulder.pitch: right_shoulder.pitch
    right_shoulder.roll: right_shoulder.roll
    right_shoulder.yaw: right_shoulder.yaw
    right_elbow: right_elbow
    right_wrist.flex: right_wrist.flex
    right_wrist.dev: right_wrist.dev
    left_hip.pitch: left_hip.pitch
    left_hip.roll: left_hip.roll
    left_knee: left_knee
    left_ankle: left_ankle
    right_hip.pitch: right_hip.pitch
    right_hip.roll: right_hip.roll
    right_knee: right_knee
    right_ankle: right_ankle
