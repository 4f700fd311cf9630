# A humanoid marionette on one Dynamixel Protocol 2.0 bus with mixed models: waist (XM430), head (ball,
# XL330), arms (ball shoulder XL430, elbow XL430, universal wrist XL330), legs (universal hip and knee on
# MX-28, ankle XL330). 24 servo-driven DoFs, 5 effectors. x forward, y left, z up; metres.
name: marionette
buses:
  main: {driver: dynamixel, protocol: 2, baud: 1000000, timeout_ms: 20}
joints:
  base: {type: fixed}
  waist:
    parent: base
    type: revolute
    offset: [0, 0, 0.10]
    axis: [0, 0, 1]
    limits: [-45, 45]
    servo: {bus: main, id: 1, model: XM430-W350}
  neck:
    parent: waist
    type: ball
    offset: [0, 0, 0.30]
    dofs:
      - {name: yaw,   axis: [0, 0, 1], limits: [-80, 80], servo: {bus: main, id: 2, model: XL330-M288}}
      - {name: pitch, axis: [0, 1, 0], limits: [-40, 40], servo: {bus: main, id: 3, model: XL330-M288}}
      - {name: roll,  axis: [1, 0, 0], limits: [-30, 30], servo: {bus: main, id: 4, model: XL330-M288, direction: -1}}
  left_shoulder:
    parent: waist
    type: ball
    offset: [0, 0.12, 0.25]
    dofs:
      - {name: pitch, axis: [0, 1, 0], limits: [-170, 60],  servo: {bus: main, id: 5, model: XL430-W250}}
      - {name: roll,  axis: [1, 0, 0], limits: [-10, 120],  servo: {bus: main, id: 6, model: XL430-W250, direction: -1}}
      - {name: yaw,   axis: [0, 0, 1], limits: [-90, 90],   servo: {bus: main, id: 7, model: XL430-W250}}
  left_elbow:
    parent: left_shoulder
    type: revolute
    offset: [0, 0, -0.15]
    axis: [0, 1, 0]
    limits: [-140, 0]
    servo: {bus: main, id: 8, model: XL430-W250}
  left_wrist:
    parent: left_elbow
    type: universal
    offset: [0, 0, -0.13]
    dofs:
      - {name: flex, axis: [0, 1, 0], limits: [-70, 70], servo: {bus: main, id: 9, model: XL330-M288}}
      - {name: dev,  axis: [1, 0, 0], limits: [-30, 30], servo: {bus: main, id: 10, model: XL330-M288}}
  right_shoulder:
    parent: waist
    type: ball
    offset: [0, -0.12, 0.25]
    dofs:
      - {name: pitch, axis: [0, 1, 0], limits: [-170, 60],  servo: {bus: main, id: 11, model: XL430-W250, direction: -1}}
      - {name: roll,  axis: [1, 0, 0], limits: [-120, 10],  servo: {bus: main, id: 12, model: XL430-W250}}
      - {name: yaw,   axis: [0, 0, 1], limits: [-90, 90],   servo: {bus: main, id: 13, model: XL430-W250}}
  right_elbow:
    parent: right_shoulder
    type: revolute
    offset: [0, 0, -0.15]
    axis: [0, 1, 0]
    limits: [-140, 0]
    servo: {bus: main, id: 14, model: XL430-W250, direction: -1}
  right_wrist:
    parent: right_elbow
    type: universal
    offset: [0, 0, -0.13]
    dofs:
      - {name: flex, axis: [0, 1, 0], limits: [-70, 70], servo: {bus: main, id: 15, model: XL330-M288}}
      - {name: dev,  axis: [1, 0, 0], limits: [-30, 30], servo: {bus: main, id: 16, model: XL330-M288}}
  left_hip:
    parent: base
    type: universal
    offset: [0, 0.07, -0.05]
    dofs:
      - {name: pitch, axis: [0, 1, 0], limits: [-100, 45], servo: {bus: main, id: 17, model: MX-28}}
      - {name: roll,  axis: [1, 0, 0], limits: [-20, 45],  servo: {bus: main, id: 18, model: MX-28}}
  left_knee:
    parent: left_hip
    type: revolute
    offset: [0, 0, -0.20]
    axis: [0, 1, 0]
    limits: [0, 130]
    servo: {bus: main, id: 19, model: MX-28}
  left_ankle:
    parent: left_knee
    type: revolute
    offset: [0, 0, -0.20]
    axis: [0, 1, 0]
    limits: [-45, 45]
    servo: {bus: main, id: 20, model: XL330-M288}
  right_hip:
    parent: base
    type: universal
    offset: [0, -0.07, -0.05]
    dofs:
      - {name: pitch, axis: [0, 1, 0], limits: [-100, 45], servo: {bus: main, id: 21, model: MX-28, direction: -1}}
      - {name: roll,  axis: [1, 0, 0], limits: [-45, 20],  servo: {bus: main, id: 22, model: MX-28}}
  right_knee:
    parent: right_hip
    type: revolute
    offset: [0, 0, -0.20]
    axis: [0, 1, 0]
    limits: [0, 130]
    servo: {bus: main, id: 23, model: MX-28, direction: -1}
  right_ankle:
    parent: right_knee
    type: revolute
    offset: [0, 0, -0.20]
    axis: [0, 1, 0]
    limits: [-45, 45]
    servo: {bus: main, id: 24, model: XL330-M288}
effectors:
  head: {joint: neck, offset: [0, 0, 0.09]}
  left_hand: {joint: left_wrist, offset: [0, 0, -0.06]}
  right_hand: {joint: right_wrist, offset: [0, 0, -0.06]}
  left_foot: {joint: left_ankle, offset: [0.04, 0, -0.04]}
  right_foot: {joint: right_ankle, offset: [0.04, 0, -0.04]}
poses:
  rest:
    left_shoulder.roll: 10
    right_shoulder.roll: -10
    left_elbow: -20
    right_elbow: -20
    left_knee: 5
    right_knee: 5
  t_pose:
    left_shoulder.roll: 90
    right_shoulder.roll: -90
  bow:
    waist: 0
    neck.pitch: 30
    left_shoulder.pitch: -20
    right_shoulder.pitch: -20
    left_elbow: -60
    right_elbow: -60
ik:
  rest_pose: rest
guiding:                      # look_at: the head leads, the waist follows (docs/motion.md, "Guiding tracks")
  gaze:
    eye: head                 # line of sight: x of the head effector's frame
    chain:
      - {pan: neck.yaw, tilt: neck.pitch, weight: 0.8}
      - {pan: waist, weight: 0.2, follow_ms: 400}
safety:
  max_velocity: 150
  max_acceleration: 900
  startup_duration: 1.0
  on_exit: {pose: rest, torque: off}
  watchdog_ms: 500
