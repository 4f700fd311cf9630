# A two-jaw gripper from a URDF with a <mimic> jaw (gripper.urdf), one servo per jaw: commands name the
# left jaw (the leader); the right jaw's servo gets multiplier x left + offset (= -left here), clamped
# into its own limits and slew-limited at its own max_velocity by the safety layer.
name: gripper
urdf: gripper.urdf
buses:
  main: {driver: dynamixel, protocol: 2, baud: 1000000}
servos:
  wrist: {bus: main, id: 1, model: XL330-M288}
  jaw_left: {bus: main, id: 2, model: XL330-M288}
  jaw_right: {bus: main, id: 3, model: XL330-M288}
limits:
  wrist: [-120, 120]
safety:
  max_velocity: 90          # deg/s, every servo (the mimic jaw too)
  max_acceleration: 600     # deg/s^2
poses:
  rest: {jaw_left: 10}
  open: {jaw_left: 45}
  closed: {jaw_left: 0}
