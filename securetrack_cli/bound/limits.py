"""The numerical limits shared by both ways of solving eq. (22)."""

#: Value-iteration bound beyond which (with no stabilising gains found) J is +inf.
DIVERGENCE_RATIO = 1e12
#: Certify a policy evaluation only if every recurrent Y_j >= CERT_MARGIN * pi_j * lambda_min(W).
CERT_MARGIN = 0.5
#: Stationary probabilities below this are treated as transient (exactly 0): such a mode
#: changes J by O(pi_j) relative, far below any tolerance, and would underflow the solver.
PI_TRANSIENT = 1e-13
#: Policy-iteration (Newton) steps from one start before it is abandoned: convergence is
#: quadratic near the fixed point, so a start that needs more is not close enough.
MAX_NEWTON = 60
