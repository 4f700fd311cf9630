# A YAML rig that takes its skeleton from a URDF and adds the servo mapping, limits and poses.
name: arm_servos
urdf: arm.urdf
buses:
  main: {driver: dynamixel, protocol: 2, baud: 1000000}
servos:
  pan: {bus: main, id: 1, model: XL430-W250}
  lift: {bus: main, id: 2, model: XL430-W250, direction: -1}
  roll: {bus: main, id: 3, model: XL330-M288}
limits:
  roll: [-150, 150]
effectors:
  pointer: {joint: tool_mount, offset: [0.05, 0, 0]}
poses:
  rest: {lift: 20}
