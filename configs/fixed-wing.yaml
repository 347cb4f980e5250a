# yaml-language-server: $schema=../docs/scenario.schema.json
# A scenario of the user's own words: a small fixed-wing UAV flying a circle at 100 m,
# as a point mass with drag (north, east, altitude; Ts = 0.1 s). It fixes its position
# with a GPS (jammed in bursts: a jammed receiver loses its fix) or with visual odometry
# from a downward camera (`vo_camera`: north and east only, D steps of computing: the
# `wait` axis); a barometer measures the altitude at every step. Its words (gps,
# vo_camera, north [m], ...) are the ones the tables and figures use.
#   securetrack validate configs/fixed-wing.yaml
#   securetrack sweep configs/fixed-wing.yaml
#   securetrack simulate configs/fixed-wing.yaml --policy optimal --policy gps --policy vo_camera
#   securetrack plot results/fixed-wing-simulate.h5
name: fixed-wing

plant:
  time: continuous            # position' = velocity, velocity' = -drag velocity + u
  sample_time: 0.1
  states: [north, east, alt, v_north, v_east, v_climb]
  units: [m, m, m, m/s, m/s, m/s]
  A: [[0, 0, 0, 1, 0, 0],
      [0, 0, 0, 0, 1, 0],
      [0, 0, 0, 0, 0, 1],
      [0, 0, 0, -0.1, 0, 0],
      [0, 0, 0, 0, -0.1, 0],
      [0, 0, 0, 0, 0, -0.5]]
  B: [[0, 0, 0], [0, 0, 0], [0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]

sensors:
  - name: gps                 # S1: 1.5 m horizontal, 2.5 m vertical (1-sigma)
    measured: [north, east, alt]
    noise: [2.25, 2.25, 6.25]
    jam: loss
  - name: vo_camera           # S2: 2 m per axis, never jammed, wait D from the axis below
    measured: [north, east]
    noise: 4.0
  - name: baro                # 1 m (1-sigma) on the altitude, every step
    measured: [alt]
    noise: 1.0
    always_on: true

attack:
  model: bursty               # at alpha = 0.5 a burst lasts 1 / (1 - 0.8) = 5 steps
  correlation: 0.6

noise:
  # ~1 m/s^2 of gusts held over Ts: velocity increments 0.1 m/s
  process: [2.5e-5, 2.5e-5, 2.5e-5, 1.0e-2, 1.0e-2, 1.0e-2]
  initial: [1.0, 1.0, 1.0, 0.01, 0.01, 0.01]

wait: [0, 2]
alpha: {start: 0.0, stop: 1.0, step: 0.05}
grid:
  p: {start: 0.0, stop: 1.0, step: 0.05}
  q: {start: 0.0, stop: 1.0, step: 0.05}

simulation:
  reference:
    states: [north, east, alt]
    center: [50.0, 0.0, 100.0]
    radius: 50.0
    period: 60.0
  initial: reference          # start on the circle (origin: at 0 m, 100 m below it)
  duration: 60.0
  weights:
    state: [1.0, 1.0, 1.0, 0.1, 0.1, 0.1]
    input: 1.0
  runs: 100
  alpha: 0.3
  robust: [0.1, 0.9]
