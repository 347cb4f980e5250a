"""The scenario's physics as plain data, numpy only: the plant, sensors and attacker
(:mod:`.system`), the paper's quadrotor (:mod:`.quadrotor`, eqs. 25-26), the small linear
algebra behind them (:mod:`.linalg`: zero-order hold, observability) and the
sensor-selection Markov chain (:mod:`.chain`, eq. 5 and its general form)."""
