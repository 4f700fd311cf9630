# The animatronic head looks around: the eyes lead and the neck follows a moment later (two layered
# keyframe tracks), with blinks between glances. About 8 s.
name: look_around
rig: ../rigs/animatronic_head.yaml
rate: 50
tracks:
  - name: eyes
    interp: catmull-rom
    keyframes:
      - {at: 0.0, joints: {eyes.pan: 0, eyes.tilt: 0}}
      - {at: 0.6, joints: {eyes.pan: 25, eyes.tilt: -12}}
      - {at: 1.6, joints: {eyes.pan: 8, eyes.tilt: -4}}
      - {at: 2.6, joints: {eyes.pan: -28, eyes.tilt: -6}}
      - {at: 3.8, joints: {eyes.pan: -8, eyes.tilt: 0}}
      - {at: 4.8, joints: {eyes.pan: 5, eyes.tilt: 15}}
      - {at: 6.0, joints: {eyes.pan: 0, eyes.tilt: 4}}
      - {at: 7.5, joints: {eyes.pan: 0, eyes.tilt: 0}}
  - name: neck
    interp: catmull-rom
    keyframes:
      - {at: 0.0, joints: {neck.pan: 0, neck.tilt: 0}}
      - {at: 0.5, joints: {neck.pan: 0, neck.tilt: 0}}
      - {at: 1.6, joints: {neck.pan: 35, neck.tilt: -12}}
      - {at: 3.8, joints: {neck.pan: -40, neck.tilt: -5}}
      - {at: 6.0, joints: {neck.pan: 5, neck.tilt: 12}}
      - {at: 7.5, joints: {neck.pan: 0, neck.tilt: 0}}
  - name: blink
    steps:
      - hold: 1.7
      - {joints: {upper_lid: 15, lower_lid: -15}, duration: 0.13, interp: linear}
      - {joints: {upper_lid: -10, lower_lid: 0}, duration: 0.3, interp: ease-out}
      - hold: 2.0
      - {joints: {upper_lid: 15, lower_lid: -15}, duration: 0.13, interp: linear}
      - {joints: {upper_lid: -10, lower_lid: 0}, duration: 0.3, interp: ease-out}
      - hold: 1.5
      - {joints: {upper_lid: -30}, duration: 0.4}
      - {joints: {upper_lid: -10}, duration: 0.6}
