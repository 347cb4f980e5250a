"""Sensor-selection policies: box coordinates of switching matrices (:mod:`.box`), the
optimum past the grid and its certificate (:mod:`.search`), the regime of an optimum and
where it changes (:mod:`.regimes`), and the defences for an unknown or changing alpha
(:mod:`.robust`, :mod:`.adaptive`)."""
