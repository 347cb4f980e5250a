"""The steady-state bound J_est = tr(Pibar) of eq. (22): one entry (:mod:`.solve`) that
picks the kernel itself, the decoupling into blocks (:mod:`.decouple`), the paper's
structure (:mod:`.paper`) and the general one (:mod:`.general`), their compiled
:mod:`.kernels`, the maps of eq. (21) in numpy (:mod:`.maps`) and the plain reference
solver the tests measure them against (:mod:`.reference`)."""
