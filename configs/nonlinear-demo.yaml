# The nonlinear rigid-body plant (eqs. 25-26) tracking the paper's circle.
# The paper's W = I (unit-variance noise on every state, attitudes included, every 0.1 s)
# and Q = R = I make the linear plan ask for tilts of several radians: fine for the
# linearised model, but the real quadrotor tumbles. This scenario keeps the physics and
# the sensors' 1:4 GPS:camera noise ratio with physically sized noises and weights.
#   securetrack simulate configs/nonlinear-demo.yaml --alpha 0.2 --wait 0 --plant nonlinear
name: nonlinear-demo
measured: all
noise:
  process: [1.0e-2, 1.0e-2, 1.0e-2, 1.0e-6, 1.0e-6, 1.0e-6, 1.0e-2, 1.0e-2, 1.0e-2, 1.0e-6, 1.0e-6, 1.0e-6]
  gps: 1.0e-2
  camera: 4.0e-2
  initial: 1.0e-4
wait: [0, 1, 2]
alpha: {start: 0.0, stop: 1.0, step: 0.05}
grid:
  p: {start: 0.0, stop: 1.0, step: 0.05}
  q: {start: 0.0, stop: 1.0, step: 0.05}
simulation:
  reference: {center: [0.0, 0.0, 30.0], radius: 30.0, period: 120.0}
  duration: 120.0
  weights:
    state: [0.1, 0.1, 0.1, 30.0, 30.0, 30.0, 3.0, 3.0, 3.0, 1.0, 1.0, 1.0]
    input: [1.0, 100.0, 100.0, 100.0]
  runs: 50
  seed: 2017
  plant: nonlinear
