# The YAML translation of arm.urdf (degrees in YAML): must give identical FK.
name: arm
joints:
  base_link: {type: fixed}
  pan:
    parent: base_link
    type: revolute
    offset: [0, 0, 0.1]
    orientation: {rpy: [0, 0, 17.188733853924695]}
    axis: [0, 0, 1]
    limits: [-114.59155902616465, 114.59155902616465]
  lift:
    parent: pan
    type: revolute
    offset: [0.02, 0, 0.05]
    orientation: {rpy: [5.729577951308232, -11.459155902616464, 22.918311805232928]}
    axis: [0, 1, 0]
    limits: [-85.94366926962348, 85.94366926962348]
  roll:
    parent: lift
    type: revolute
    offset: [0.15, 0, 0]
    axis: [0.7071067811865476, 0.7071067811865476, 0]
  slide:
    parent: roll
    type: prismatic
    offset: [0.05, 0.01, 0]
    orientation: {rpy: [0, 28.64788975654116, 0]}
    axis: [1, 0, 0]
    limits: [0, 0.1]
  tool_mount:
    parent: slide
    type: fixed
    offset: [0.03, 0, 0]
    orientation: {quaternion: [0.7071067811865476, 0, 0, 0.7071067811865476]}
effectors:
  link1: {joint: pan}
  link2: {joint: lift}
  link3: {joint: roll}
  slider_link: {joint: slide}
  tool: {joint: tool_mount}
