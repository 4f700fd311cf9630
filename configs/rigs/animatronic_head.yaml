# A small animatronic head on Dynamixel Protocol 2.0: neck pan/tilt (XM430), jaw, eyes pan/tilt and
# eyelids (XL330). The eyes pan and tilt together on one linkage (`eyes`); each eye adds a few degrees of
# its own pan (`left_eye`, `right_eye`) to converge on near points. x forward, z up; metres.
name: animatronic_head
buses:
  head: {driver: dynamixel, protocol: 2, baud: 1000000}
joints:
  base: {type: fixed}
  neck:
    parent: base
    type: universal
    offset: [0, 0, 0.05]
    dofs:
      - {name: pan,  axis: [0, 0, 1], limits: [-90, 90], servo: {bus: head, id: 1, model: XM430-W350}}
      - {name: tilt, axis: [0, 1, 0], limits: [-35, 35], servo: {bus: head, id: 2, model: XM430-W350, direction: -1}}
  skull:
    parent: neck
    type: fixed
    offset: [0, 0, 0.08]
  jaw:
    parent: skull
    type: revolute
    offset: [0.02, 0, -0.01]
    axis: [0, 1, 0]
    limits: [0, 30]
    servo: {bus: head, id: 3, model: XL330-M288}
  eyes:
    parent: skull
    type: universal
    offset: [0.06, 0, 0.03]
    dofs:
      - {name: pan,  axis: [0, 0, 1], limits: [-35, 35], servo: {bus: head, id: 4, model: XL330-M288}}
      - {name: tilt, axis: [0, 1, 0], limits: [-25, 25], servo: {bus: head, id: 5, model: XL330-M288}}
  left_eye:                     # vergence: the left eye's own pan on top of the linkage
    parent: eyes
    type: revolute
    offset: [0, 0.03, 0]
    axis: [0, 0, 1]
    limits: [-15, 15]
    servo: {bus: head, id: 6, model: XL330-M288}
  right_eye:
    parent: eyes
    type: revolute
    offset: [0, -0.03, 0]
    axis: [0, 0, 1]
    limits: [-15, 15]
    servo: {bus: head, id: 7, model: XL330-M288}
  upper_lid:
    parent: skull
    type: revolute
    offset: [0.06, 0, 0.045]
    axis: [0, 1, 0]
    limits: [-40, 20]
    max_velocity: 450           # eyelids are light and blinks are fast (XL330 no-load: 618 deg/s)
    max_acceleration: 20000
    servo: {bus: head, id: 8, model: XL330-M288}
  lower_lid:
    parent: skull
    type: revolute
    offset: [0.06, 0, 0.015]
    axis: [0, 1, 0]
    limits: [-20, 30]
    max_velocity: 450
    max_acceleration: 20000
    servo: {bus: head, id: 9, model: XL330-M288, direction: -1}
effectors:
  chin: {joint: jaw, offset: [0.06, 0, -0.02]}
  gaze: {joint: eyes, offset: [0.5, 0, 0]}
  nose: {joint: skull, offset: [0.09, 0, 0.01]}
poses:
  rest: {upper_lid: -10}
  closed_eyes: {upper_lid: 15, lower_lid: -15}
  surprised: {upper_lid: -35, jaw: 20, neck.tilt: -10}
ik:
  rest_pose: rest
guiding:                        # look_at / blink / jaw_from_audio defaults (docs/motion.md, "Guiding tracks")
  gaze:
    eye: eyes                   # line of sight: x of the eyes' frame, between the two eyes
    chain:                      # eyes lead (60 % of the angle at rest), the neck follows (40 %, 250 ms lag)
      - {pan: eyes.pan, tilt: eyes.tilt, weight: 0.6}
      - {pan: neck.pan, tilt: neck.tilt, weight: 0.4, follow_ms: 250}
    vergence:
      - {eye: left_eye, pan: left_eye}
      - {eye: right_eye, pan: right_eye}
  blink: {upper_lid: 15, lower_lid: -15}
  jaw: jaw
safety:
  max_velocity: 200
  max_acceleration: 1500
  startup_duration: 0.8
  on_exit: {pose: rest, torque: off}
