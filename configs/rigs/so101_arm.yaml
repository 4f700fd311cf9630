# A 6-DoF desk arm on Feetech STS3215 servos with SO-101-like proportions: shoulder pan, shoulder lift,
# elbow flex, wrist flex, wrist roll and a gripper jaw. x forward, z up; metres.
name: so101_arm
buses:
  arm: {driver: feetech, protocol: sts, baud: 1000000, timeout_ms: 20}
joints:
  base: {type: fixed}
  shoulder_pan:
    parent: base
    type: revolute
    offset: [0, 0, 0.0624]
    axis: [0, 0, 1]
    limits: [-110, 110]
    servo: {bus: arm, id: 1, model: STS3215}
  shoulder_lift:
    parent: shoulder_pan
    type: revolute
    offset: [0.0304, 0, 0.0542]
    axis: [0, 1, 0]
    limits: [-100, 100]
    servo: {bus: arm, id: 2, model: STS3215, direction: -1}
  elbow_flex:
    parent: shoulder_lift
    type: revolute
    offset: [0.028, 0, 0.1125]
    axis: [0, 1, 0]
    limits: [-100, 90]
    servo: {bus: arm, id: 3, model: STS3215}
  wrist_flex:
    parent: elbow_flex
    type: revolute
    offset: [0.1349, 0, 0.0052]
    axis: [0, 1, 0]
    limits: [-100, 100]
    servo: {bus: arm, id: 4, model: STS3215}
  wrist_roll:
    parent: wrist_flex
    type: revolute
    offset: [0.0611, 0, 0]
    axis: [1, 0, 0]
    limits: [-160, 160]
    servo: {bus: arm, id: 5, model: STS3215}
  gripper:
    parent: wrist_roll
    type: revolute
    offset: [0.02, 0, -0.02]
    axis: [0, 1, 0]
    limits: [-10, 100]
    servo: {bus: arm, id: 6, model: STS3215}
effectors:
  tool: {joint: wrist_roll, offset: [0.098, 0, 0]}
  jaw_tip: {joint: gripper, offset: [0.07, 0, 0]}
poses:
  rest: {shoulder_lift: -90, elbow_flex: 85, wrist_flex: 60}
  ready: {shoulder_lift: -30, elbow_flex: 40, wrist_flex: -10}
  open: {gripper: 60}
ik:
  rest_pose: ready
safety:
  max_velocity: 120
  max_acceleration: 720
  startup_duration: 1.0
  on_exit: {pose: rest, torque: off}
