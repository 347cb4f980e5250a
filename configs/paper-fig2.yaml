# The paper's scenario (Katewa et al., Section V, Fig. 2): quadrotor hovering model,
# every state measured by both sensors, W = V1 = I, V2 = 4 I, camera waits D = 0, 1, 2.
# Every key is written out; all but `name` are optional and default to these values.
# Numbers in exponent form need a decimal point and a signed exponent (1.0e-9, 1.0e+3):
# YAML 1.1 reads 1e-9 as a string.
name: paper-fig2

model:                        # quadrotor physical parameters (Section V-A)
  mass: 0.468                 # m [kg]
  gravity: 9.81               # g [m/s^2]
  drag: [1.0, 1.0, 1.0]       # Dx, Dy, Dz translational drag [kg/s]
  inertia: [4.85e-3, 4.85e-3, 8.801e-3]   # Ixx, Iyy, Izz [kg m^2]
  sample_time: 0.1            # Ts of the zero-order-hold discretisation [s]

# States seen by both sensors (the rows of C): `all`, or a list of names from
# x, y, z, roll, pitch, yaw, vx, vy, vz, roll_rate, pitch_rate, yaw_rate.
measured: all

noise:                        # a number s means s*I, a list diag(list), a list of lists the matrix
  process: 1.0                # W, process noise (12 x 12, symmetric positive definite)
  gps: 1.0                    # V1, GPS measurement noise (b x b, b = number of measured states, SPD)
  camera: 4.0                 # V2, camera measurement noise (b x b, SPD)
  initial: 1.0                # X0, initial state covariance (12 x 12, positive semi-definite)

wait: [0, 1, 2]               # camera computation delays D [samples]; non-negative integers

alpha: {start: 0.0, stop: 1.0, step: 0.01}   # GPS attack probabilities; stop is inclusive

grid:                         # the policy grid searched for the optimum (eq. 24)
  p: {start: 0.0, stop: 1.0, step: 0.01}     # P(GPS -> camera)
  q: {start: 0.0, stop: 1.0, step: 0.01}     # P(camera -> GPS)

solver:
  tol: 1.0e-9                 # relative tolerance of the fixed point of eq. (22)
  max_iter: 100000            # value-iteration cap before a point is declared divergent

simulation:                   # closed-loop Monte Carlo (Section V-B)
  reference:                  # circular reference trajectory
    center: [0.0, 0.0, 30.0]  # [m]
    radius: 30.0              # [m]
    period: 60.0              # time per lap [s]
  duration: 60.0              # simulated time [s]
  weights:                    # LQR weights, forms as for noise
    state: 1.0                # Q (12 x 12, SPD)
    input: 1.0                # R (4 x 4, SPD)
  runs: 100                   # Monte Carlo runs
  seed: 2017                  # random seed (non-negative integer)
  plant: linear               # linear | nonlinear
  alpha: 0.2                  # attack probability simulated (Fig. 3a); --alpha overrides
  wait: 0                     # camera wait D simulated [samples]; --wait overrides
