# The quickstart demo: the marionette raises its right arm and waves three times (an additive layer on
# the elbow) while it looks at its hand and breathes. About 6 s.
#   puppet run configs/scripts/wave.yaml
name: wave
description: raise the right arm, wave three times, look at the hand, breathe
rig: ../rigs/marionette.yaml
rate: 50
tracks:
  - name: arm
    steps:
      - {pose: rest, duration: 0.5}
      - joints: {right_shoulder.roll: -80, right_shoulder.yaw: -90, right_elbow: -75}
        duration: 1.0
      - hold: 3.0                       # the wave layer below swings the elbow meanwhile
      - {pose: rest, duration: 1.3, interp: min-jerk}
  - name: wave
    mode: add
    start: 1.5
    interp: catmull-rom
    keyframes:
      - {at: 0.0, joints: {right_elbow: 0}}
      - {at: 0.4, joints: {right_elbow: 20}}
      - {at: 0.9, joints: {right_elbow: -20}}
      - {at: 1.4, joints: {right_elbow: 20}}
      - {at: 1.9, joints: {right_elbow: -20}}
      - {at: 2.4, joints: {right_elbow: 15}}
      - {at: 3.0, joints: {right_elbow: 0}}
  - name: head
    steps:
      - hold: 0.6
      - {joints: {neck.yaw: -25, neck.pitch: -10, neck.roll: 8}, duration: 0.8}
      - hold: 3.0
      - {joints: {neck.yaw: 0, neck.pitch: 0, neck.roll: 0}, duration: 1.0}
  - include: breathing.yaml
