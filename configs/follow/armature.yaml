# A desk-top input armature ("waldo") for the marionette: a 6-DoF half-scale stick figure on Feetech
# STS3215 servos, torque off, moved by hand: waist, head yaw and pitch, right shoulder pitch and roll,
# right elbow. Its readings drive the marionette through configs/follow/armature-marionette.yaml.
# x forward, y left, z up; metres.
name: armature
buses:
  waldo: {driver: feetech, protocol: sts, baud: 1000000, timeout_ms: 20}
joints:
  base: {type: fixed}
  waist:
    parent: base
    type: revolute
    offset: [0, 0, 0.05]
    axis: [0, 0, 1]
    limits: [-90, 90]
    servo: {bus: waldo, id: 1, model: STS3215}
  head:
    parent: waist
    type: universal
    offset: [0, 0, 0.15]
    dofs:
      - {name: yaw,   axis: [0, 0, 1], limits: [-100, 100], servo: {bus: waldo, id: 2, model: STS3215}}
      - {name: pitch, axis: [0, 1, 0], limits: [-60, 60],   servo: {bus: waldo, id: 3, model: STS3215, direction: -1}}
  shoulder:
    parent: waist
    type: universal
    offset: [0, -0.06, 0.12]
    dofs:
      - {name: pitch, axis: [0, 1, 0], limits: [-175, 90],  servo: {bus: waldo, id: 4, model: STS3215}}
      - {name: roll,  axis: [1, 0, 0], limits: [-150, 30],  servo: {bus: waldo, id: 5, model: STS3215}}
  elbow:
    parent: shoulder
    type: revolute
    offset: [0, 0, -0.075]
    axis: [0, 1, 0]
    limits: [-150, 10]
    servo: {bus: waldo, id: 6, model: STS3215}
effectors:
  hand: {joint: elbow, offset: [0, 0, -0.095]}
poses:
  rest: {}
safety:
  max_velocity: 360
  startup_duration: 0.5
  on_exit: {torque: off}
