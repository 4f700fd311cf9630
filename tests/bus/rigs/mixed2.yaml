name: mixed2
buses:
  dxl: {driver: dynamixel, protocol: 2, baud: 1000000}
  sts: {driver: feetech, protocol: sts, baud: 1000000}
  ax: {driver: dynamixel, protocol: 1, baud: 1000000}
  scs: {driver: feetech, protocol: scs, baud: 1000000}
joints:
  base: {type: fixed}
  yaw:
    parent: base
    type: revolute
    axis: [0, 0, 1]
    limits: [-100, 100]
    servo: {bus: dxl, id: 1, model: MX-28, zero: 2048}
  pitch:
    parent: yaw
    type: revolute
    axis: [0, 1, 0]
    limits: [-80, 80]
    servo: {bus: sts, id: 1, model: STS3215, zero: 2048, direction: -1}
  roll:
    parent: pitch
    type: revolute
    axis: [1, 0, 0]
    limits: [-90, 90]
    servo: {bus: sts, id: 2, model: STS3215, zero: 2048}
  jaw:
    parent: pitch
    type: revolute
    offset: [0.05, 0, 0]
    axis: [0, 1, 0]
    limits: [-60, 60]
    servo: {bus: ax, id: 4, model: AX-12A, zero: 512}
  brow:
    parent: roll
    type: revolute
    offset: [0.05, 0, 0]
    axis: [0, 1, 0]
    limits: [-45, 45]
    servo: {bus: scs, id: 7, model: SCS0009, zero: 512}
poses:
  rest: {yaw: 0, pitch: 10, roll: 0, jaw: 0, brow: 0}
safety:
  max_velocity: 240
  max_acceleration: 2000
  startup_duration: 0.3
  on_exit: {pose: rest, torque: hold}
