# The textbook 3-link planar chain: joint 1 at (0, 6), links of 5 and 4, the effector 2 beyond the last
# joint; all axes along z. At (-45, 50, 30) degrees the effector is at (9.1586, 3.9602).
name: seed_planar
buses:
  main: {driver: dynamixel, protocol: 2, baud: 1000000}
joints:
  base: {type: fixed}
  j1:
    parent: base
    type: revolute
    offset: [0, 6, 0]
    axis: [0, 0, 1]
    limits: [-170, 170]
    servo: {bus: main, id: 1, model: XL430-W250}
  j2:
    parent: j1
    type: revolute
    offset: [5, 0, 0]
    axis: [0, 0, 1]
    limits: [-170, 170]
    servo: {bus: main, id: 2, model: XL430-W250}
  j3:
    parent: j2
    type: revolute
    offset: [4, 0, 0]
    axis: [0, 0, 1]
    limits: [-170, 170]
    servo: {bus: main, id: 3, model: XL430-W250}
effectors:
  tip: {joint: j3, offset: [2, 0, 0]}
poses:
  rest: {j1: 0, j2: 0, j3: 0}
  seed: {j1: -45, j2: 50, j3: 30}
safety:
  max_velocity: 90
  max_acceleration: 360
  startup_duration: 0.5
  on_exit: {pose: rest, torque: off}
