# An idle layer for the marionette: slow breathing (chest, shoulders, head), added on top of whatever
# the other tracks do. Other scripts include it as a track: `- include: breathing.yaml`.
name: breathing
rig: ../rigs/marionette.yaml
duration: 8
tracks:
  - name: breathe
    mode: add
    loop: true
    keyframes:
      - {at: 0, joints: {neck.pitch: 0, left_shoulder.roll: 0, right_shoulder.roll: 0, waist: 0}}
      - {at: 1.6, joints: {neck.pitch: -3, left_shoulder.roll: 3, right_shoulder.roll: -3, waist: 1.5}}
      - {at: 4, joints: {neck.pitch: 0, left_shoulder.roll: 0, right_shoulder.roll: 0, waist: 0}}
