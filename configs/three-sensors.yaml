# yaml-language-server: $schema=../docs/scenario.schema.json
# More than two selectable sensors (the paper's Remark 2): a planar vehicle
# (double integrator in x and y, Ts = 0.1 s) that can fix its position with a GPS
# (accurate, jammed), a camera (secure, noisy, D steps of computing: the `wait` axis) or
# ultra-wideband ranging to beacons (UWB: in between, one step of computing, and out of
# the GNSS band the jammer attacks; its noise is raised only a little, by spill-over). The policy is the 3 x 3 switching
# matrix: after sensor i measures (or is tried and jammed) the next one is j w.p. P[i, j].
#   securetrack optimize configs/three-sensors.yaml
#   securetrack simulate configs/three-sensors.yaml --policy optimal --alpha 0.6 --wait 2
#   securetrack plot results/three-sensors-optimize.h5
name: three-sensors

plant:
  time: continuous            # x' = v, v' = u (+ noise), zero-order hold at sample_time
  sample_time: 0.1
  states: [x, y, vx, vy]
  A: [[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0], [0, 0, 0, 0]]
  B: [[0, 0], [0, 0], [1, 0], [0, 1]]

sensors:
  - name: gps                 # S1: 1.5 m (1-sigma) per axis, lost while jammed
    measured: [x, y]
    noise: 2.25
    jam: loss
  - name: camera              # S2: 3 m per axis, never jammed, wait D from the axis below
    measured: [x, y]
    noise: 9.0
  - name: uwb                 # S3: 2 m per axis, 1 step of computing, noise x 1.5 jammed
    measured: [x, y]
    noise: 4.0
    wait: 1
    jam: noise

attack:
  model: bernoulli
  inflation: 1.5

noise:
  # ~1 m/s^2 of unmodelled acceleration held over Ts: velocity increments 0.1 m/s
  process: [2.5e-5, 2.5e-5, 1.0e-2, 1.0e-2]
  initial: [1.0, 1.0, 0.01, 0.01]

wait: [0, 2]
alpha: {start: 0.0, stop: 1.0, step: 0.1}

simulation:
  reference:
    states: [x, y]
    center: [0.0, 0.0]
    radius: 30.0
    period: 60.0
  weights:
    state: [1.0, 1.0, 0.1, 0.1]
    input: 1.0
  runs: 100
