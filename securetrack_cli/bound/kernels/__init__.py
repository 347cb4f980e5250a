"""The compiled (numba) solvers of eq. (22): the paper's structure (:mod:`.paper`), the
general folded MJLS (:mod:`.general`), their shared helpers (:mod:`.common`), and
compiling or loading any compiled kernel (:mod:`.compile`)."""
