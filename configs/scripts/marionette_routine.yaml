# A 30-second marionette routine in layers: the body track (poses, a bow, both hands reaching forward by
# IK, a little march), the wave (included script) in the middle, a head that looks around on its own
# track, and the breathing layer under everything.   puppet run configs/scripts/marionette_routine.yaml
name: marionette_routine
description: 30 s routine - T-pose, bow, wave, reach and clap, march, look around, bow
rig: ../rigs/marionette.yaml
rate: 50
duration: 30
tracks:
  - name: body
    ik_lock: [waist, "*hip*", "*knee", "*ankle"]
    steps:
      - {pose: rest, duration: 1.0}
      - {pose: t_pose, duration: 1.5, interp: min-jerk}
      - hold: 0.6
      - {pose: rest, duration: 1.2}
      - {pose: bow, duration: 1.4, interp: ease-in-out}
      - hold: 0.8
      - {pose: rest, duration: 1.5, interp: min-jerk}   # t = 8.0
      - hold: 6.0                                       # the wave (included below) plays here
      - ik:                                             # t = 14.0: both hands forward
          left_hand: {position: [0.22, 0.09, 0.22]}
          right_hand: {position: [0.22, -0.09, 0.22]}
        duration: 1.4
      - repeat: 3                                       # clap
        steps:
          - {ik: {left_hand: {offset: [0, -0.04, 0]}, right_hand: {offset: [0, 0.04, 0]}}, duration: 0.25}
          - {ik: {left_hand: {offset: [0, 0.04, 0]}, right_hand: {offset: [0, -0.04, 0]}}, duration: 0.3}
      - {pose: rest, duration: 1.2}                     # t = 18.25
      - repeat: 3                                       # march on the spot
        steps:
          - {joints: {left_hip.pitch: -35, left_knee: 60, right_hip.pitch: 0, right_knee: 5,
                      left_shoulder.pitch: 20, right_shoulder.pitch: -20}, duration: 0.7}
          - {joints: {left_hip.pitch: 0, left_knee: 5, right_hip.pitch: -35, right_knee: 60,
                      left_shoulder.pitch: -20, right_shoulder.pitch: 20}, duration: 0.7}
      - {pose: rest, duration: 0.8}                     # t = 23.25
      - hold: 3.6                                       # the head looks around meanwhile
      - {pose: bow, duration: 1.4}                      # t = 28.25
      - hold: 0.6
      - {pose: rest, duration: 1.15, interp: min-jerk}  # t = 30.0
  - include: wave.yaml
    name: wave
    start: 8.0
  - name: head
    start: 23.25
    interp: catmull-rom
    keyframes:
      - {at: 0.0, joints: {neck.yaw: 0, neck.pitch: 0}}
      - {at: 0.9, joints: {neck.yaw: 45, neck.pitch: -10}}
      - {at: 1.9, joints: {neck.yaw: -50, neck.pitch: 5}}
      - {at: 2.8, joints: {neck.yaw: 20, neck.pitch: -15}}
      - {at: 3.6, joints: {neck.yaw: 0, neck.pitch: 0}}
  - include: breathing.yaml
