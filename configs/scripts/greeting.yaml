# The animatronic head greets a visitor: it notices someone walking in from its left, follows them with
# eyes and neck (the eyes lead, the neck catches up, the eyes converge as the visitor comes close),
# blinks now and then, and says a line (greeting.wav, made by make_greeting_wav.py) with the jaw in sync.
# Idle life under it all: small saccades and a slow breathing nod. About 7 s.
name: greeting
rig: ../rigs/animatronic_head.yaml
rate: 50
duration: 7
tracks:
  - name: look
    look_at:
      path:                                       # where the visitor's face is [m], from the head's base
        - {at: 0.0, point: [1.2, 0.9, 0.25]}
        - {at: 0.8, point: [1.2, 0.9, 0.25], interp: linear}
        - {at: 2.5, point: [0.7, 0.1, 0.2]}
        - {at: 7.0, point: [0.6, -0.05, 0.2]}
  - name: blink
    blink: {interval: [1.8, 4.0], seed: 2}
  - name: saccades
    start: 2.5
    saccades: {interval: [0.6, 1.6], amplitude: 2.5, seed: 5}
  - name: breathe
    breathe: {period: 3.5, joints: {neck.tilt: 1.5}}
  - name: voice
    start: 2.0
    jaw_from_audio: {file: greeting.wav, open: 22, attack_ms: 10, release_ms: 60}
