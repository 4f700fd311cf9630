# The animatronic head nods "yes" three times, talks a little (jaw) and blinks. About 4.5 s.
name: nod
rig: ../rigs/animatronic_head.yaml
rate: 50
tracks:
  - name: neck
    steps:
      - {pose: rest, duration: 0.4}
      - repeat: 3
        steps:
          - {joints: {neck.tilt: 18}, duration: 0.35, interp: ease-in-out}
          - {joints: {neck.tilt: -6}, duration: 0.4, interp: ease-in-out}
      - {joints: {neck.tilt: 0}, duration: 0.5, interp: min-jerk}
      - hold: 0.5
  - name: talk
    start: 2.6
    interp: catmull-rom
    keyframes:
      - {at: 0.0, joints: {jaw: 0}}
      - {at: 0.2, joints: {jaw: 18}}
      - {at: 0.4, joints: {jaw: 4}}
      - {at: 0.6, joints: {jaw: 22}}
      - {at: 0.9, joints: {jaw: 2}}
      - {at: 1.2, joints: {jaw: 0}, interp: ease-in-out}
  - name: blink
    steps:
      - hold: 1.0
      - {joints: {upper_lid: 15, lower_lid: -15}, duration: 0.13, interp: linear}
      - {joints: {upper_lid: -10, lower_lid: 0}, duration: 0.3, interp: ease-out}
      - hold: 2.2
      - {joints: {upper_lid: 15, lower_lid: -15}, duration: 0.13, interp: linear}
      - {joints: {upper_lid: -10, lower_lid: 0}, duration: 0.3, interp: ease-out}
