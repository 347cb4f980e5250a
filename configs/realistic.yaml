# yaml-language-server: $schema=../docs/scenario.schema.json
# A realistic version of the paper's question: the same quadrotor (Section V-A),
# but each sensor measures what it really measures, an IMU is always on, and the jammer
# jams in bursts. Noises are 1-sigma figures of consumer-grade hardware, squared to
# variances (the covariances below are in m^2, (m/s)^2, rad^2, (rad/s)^2).
#   securetrack validate configs/realistic.yaml      # the resolved sensors and attacker
#   securetrack sweep configs/realistic.yaml
#   securetrack simulate configs/realistic.yaml --policy optimal --alpha 0.5 --wait 2
name: realistic

model:                        # the paper's quadrotor, Ts = 0.1 s
  sample_time: 0.1

sensors:                      # S1 = gps, S2 = camera (p = P(gps -> camera), q = P(camera -> gps))
  - name: gps
    # Consumer GNSS receiver (single frequency, no RTK): horizontal ~1.5 m, vertical
    # ~2.5 m (typically 1.5-2x the horizontal), Doppler velocity ~0.1 m/s (1-sigma).
    measured: [x, y, z, vx, vy, vz]
    noise: [2.25, 2.25, 6.25, 0.01, 0.01, 0.01]
    jam: loss                 # a jammed receiver loses its fix (eq. 4)
  - name: camera
    # Visual position fix (landmark / map matching from ~30 m altitude): ~3 m per axis.
    # Its computation wait is the sweep's `wait` axis below (the paper's D).
    measured: [x, y, z]
    noise: 9.0
  - name: imu
    # MEMS IMU with attitude filter: roll/pitch ~0.01 rad (0.6 deg), yaw ~0.02 rad
    # (magnetometer-aided), gyro rates ~0.005 rad/s (1-sigma). Never jammed, always on.
    measured: [roll, pitch, yaw, roll_rate, pitch_rate, yaw_rate]
    noise: [1.0e-4, 1.0e-4, 4.0e-4, 2.5e-5, 2.5e-5, 2.5e-5]
    always_on: true

attack:                       # a jammer that, once on, tends to stay on
  model: bursty
  # P(jammed next | jammed) = alpha + c (1 - alpha): at alpha = 0.5 a burst lasts
  # 1 / (1 - 0.9) = 10 steps (1 s) on average instead of 2 for i.i.d. jamming.
  correlation: 0.8

noise:
  # Process noise of the discretised model: unmodelled accelerations (wind gusts) of
  # ~0.5 m/s^2 and angular accelerations of ~0.5 rad/s^2 (1-sigma) held over one step
  # Ts = 0.1 s: velocity / rate increments 0.5 * Ts = 0.05 (variance 2.5e-3), position /
  # angle increments 0.5 * Ts^2 / 2 = 2.5e-3 (variance 6.25e-6).
  process: [6.25e-6, 6.25e-6, 6.25e-6, 6.25e-6, 6.25e-6, 6.25e-6,
            2.5e-3, 2.5e-3, 2.5e-3, 2.5e-3, 2.5e-3, 2.5e-3]
  # Initial uncertainty: take-off position known to ~1 m, at rest (0.1 m/s), attitude
  # and rates as the IMU gives them.
  initial: [1.0, 1.0, 1.0, 1.0e-4, 1.0e-4, 4.0e-4, 1.0e-2, 1.0e-2, 1.0e-2, 2.5e-5, 2.5e-5, 2.5e-5]

wait: [0, 2, 5]               # camera computation waits D [samples] = 0, 0.2, 0.5 s

# A coarse grid: the general (bursty, per-sensor) kernel costs more per point than the
# paper's; 3 D x 21 alpha x 21 p x 21 q = 27 783 points.
alpha: {start: 0.0, stop: 1.0, step: 0.05}
grid:
  p: {start: 0.0, stop: 1.0, step: 0.05}
  q: {start: 0.0, stop: 1.0, step: 0.05}

simulation:
  reference: {center: [0.0, 0.0, 30.0], radius: 30.0, period: 120.0}
  duration: 120.0             # [s], one lap
  weights:                    # as in nonlinear-demo.yaml: track position, keep tilts small
    state: [0.1, 0.1, 0.1, 30.0, 30.0, 30.0, 3.0, 3.0, 3.0, 1.0, 1.0, 1.0]
    input: [1.0, 100.0, 100.0, 100.0]
  runs: 100
  seed: 2017
  plant: linear
