# Audit rig: unusual mappings (direction -1 with a 2:1 gear, a prismatic slider with a ratio) on a
# Dynamixel 2.0 bus, plus a Feetech STS bus (a second bus, run in parallel).
name: odd
buses:
  dxl: {driver: dynamixel, protocol: 2, baud: 1000000}
  sts: {driver: feetech, protocol: sts, baud: 1000000}
joints:
  base: {type: fixed}
  geared:
    parent: base
    type: revolute
    axis: [0, 0, 1]
    limits: [-40, 25]
    servo: {bus: dxl, id: 1, model: XL430-W250, zero: 2048, direction: -1, ratio: 2}
  slider:
    parent: geared
    type: prismatic
    axis: [1, 0, 0]
    limits: [0.0, 0.05]
    max_velocity: 0.05
    servo: {bus: dxl, id: 2, model: XM430-W350, zero: 1024, ratio: 40}
  tilt:
    parent: slider
    type: revolute
    axis: [0, 1, 0]
    limits: [-30, 70]
    servo: {bus: sts, id: 5, model: STS3215, zero: 2048, direction: -1}
poses:
  rest: {geared: 0, slider: 0.01, tilt: 0}
  far: {geared: 20, slider: 0.045, tilt: 60}
safety:
  max_velocity: 120
  max_acceleration: 800
  startup_duration: 0.4
  on_exit: {pose: rest, torque: off}
  watchdog_ms: 300
