"""Closed-loop Monte Carlo of the LQG tracker (Section V-C): its inputs and random draws
(:mod:`.inputs`), the controller of Lemma 4.2 (:mod:`.tracker`), the nonlinear rigid body
(:mod:`.plant`), the batched loop and its compiled kernel (:mod:`.montecarlo`,
:mod:`.kernel`) and the textbook yardsticks (:mod:`.plain`)."""
