# A small boat on a plane: a GNSS receiver the jammer attacks and a spoofer drags, a
# lidar SLAM fix that needs D = 2 steps of computing, and a Doppler velocity log always on.
# A GNSS ramp of 0.3 m/s on north from 30 s, a chi2 detector on the GNSS at 1 % that
# switches to the lidar on an alarm.
name: boat
plant:
  time: continuous
  sample_time: 0.1
  states: [north, east, v_north, v_east]
  units: [m, m, m/s, m/s]
  A: [[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, -0.1, 0], [0, 0, 0, -0.1]]
  B: [[0, 0], [0, 0], [1, 0], [0, 1]]
sensors:
  - name: gnss
    measured: [north, east]
    noise: 6.25
    jam: loss
  - name: lidar_slam
    measured: [north, east]
    noise: 1.0
  - name: dvl
    measured: [v_north, v_east]
    noise: 0.01
    always_on: true
attack:
  model: bernoulli
noise:
  process: [2.5e-5, 2.5e-5, 1.0e-2, 1.0e-2]
  initial: [1.0, 1.0, 0.01, 0.01]
wait: [2]
alpha: {start: 0.0, stop: 1.0, step: 0.05}
grid:
  p: {start: 0.0, stop: 1.0, step: 0.05}
  q: {start: 0.0, stop: 1.0, step: 0.05}
simulation:
  reference:
    states: [north, east]
    center: [0.0, 0.0]
    radius: 20.0
    period: 60.0
  weights:
    state: [1.0, 1.0, 0.1, 0.1]
    input: 1.0
  duration: 90.0
  alpha: 0.3
  wait: 2
  runs: 50
  seed: 7
  spoof: {sensor: gnss, kind: ramp, states: [north], start: 30.0, rate: [0.3]}
  detector: {type: chi2, sensors: [gnss], false_alarm: 0.01, on_alarm: switch, hold: 5.0}
