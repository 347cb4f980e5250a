# A coarse version of the paper's scenario that sweeps in seconds: same physics,
# D = 0, 1, alpha/p/q in steps of 0.1, 20 short Monte Carlo runs.
name: quick
measured: all
noise: {process: 1.0, gps: 1.0, camera: 4.0, initial: 1.0}
wait: [0, 1]
alpha: {start: 0.0, stop: 1.0, step: 0.1}
grid:
  p: {start: 0.0, stop: 1.0, step: 0.1}
  q: {start: 0.0, stop: 1.0, step: 0.1}
simulation:
  duration: 30.0              # [s]
  runs: 20
