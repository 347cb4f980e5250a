"""The compiled (numba) solvers of eq. (22): the paper's structure (:mod:`.paper`), the
general folded MJLS (:mod:`.general`), the fixed-point algorithm both share
(:mod:`.fixed_point`), their shared helpers (:mod:`.common`), their compiler flags
(:mod:`.flags`), and compiling or loading any compiled kernel (:mod:`.compile`)."""
