# HKVM (paper eq. 1) warm-started from the previous output as written: preset hkvm without continuity and
# tracking-loss recovery (an abduction can jump between mirrored optima in one frame; for comparison).
method: hkvm
beta: 1.6               # human -> robot vector scale
gamma: 0.0025           # weight of ||q||^2 (biases toward the open hand)
vectors:                # (origin, target) robot keypoints; the vector is target - origin
  - [index_tip, thumb_tip]
  - [middle_tip, thumb_tip]
  - [ring_tip, thumb_tip]
  - [middle_tip, index_tip]
  - [ring_tip, index_tip]
  - [ring_tip, middle_tip]
  - [wrist, thumb_tip]
  - [wrist, index_tip]
  - [wrist, middle_tip]
  - [wrist, ring_tip]
solver: newton          # newton (projected Newton, exact Hessian) or slsqp (NLopt LD_SLSQP, the paper's solver)
time_budget_ms: 100     # per-frame cap, as in the paper; null for none
cold_start:             # the first frame: every seed with every solver, lowest cost wins (picks the basin)
  seeds: [rest, mid]    # rest = zero clipped into the limits, mid = the middle of every joint range
  solvers: [newton, slsqp]
newton: {decrease_tol: 1.0e-10, gradient_tol: 1.0e-9, max_evals: 30}
slsqp: {ftol_rel: 1.0e-6, xtol_rel: 0.0, max_evals: 200}
human_hand: {length_m: 0.19, breadth_m: 0.085}   # human model for frames that carry only glove angles
continuity: null        # no temporal term
recovery: null          # no periodic fresh solve
