name: arm3
buses:
  main: {driver: dynamixel, protocol: 2, baud: 1000000}
joints:
  base: {type: fixed}
  shoulder:
    parent: base
    type: revolute
    axis: [0, 0, 1]
    limits: [-90, 90]
    servo: {bus: main, id: 1, model: XL430-W250, zero: 2048}
  elbow:
    parent: shoulder
    type: revolute
    offset: [0.1, 0, 0]
    axis: [0, 1, 0]
    limits: [-120, 45]
    servo: {bus: main, id: 2, model: XM430-W350, zero: 2048, direction: -1}
  wrist:
    parent: elbow
    type: revolute
    offset: [0.1, 0, 0]
    axis: [0, 1, 0]
    limits: [-60, 60]
    max_velocity: 90
    servo: {bus: main, id: 3, model: XL330-M288, zero: 1500, ratio: 1}
poses:
  rest: {shoulder: 0, elbow: -90, wrist: 30}
  up: {shoulder: 45, elbow: 0, wrist: 0}
safety:
  max_velocity: 180
  max_acceleration: 1000
  startup_duration: 0.5
  on_exit: {pose: rest, torque: off}
  watchdog_ms: 500
