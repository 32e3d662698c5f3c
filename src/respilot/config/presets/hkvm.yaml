# HKVM base retargeter (ResPilot paper eq. 1) with the paper's cost, respilot's fast solver, continuity and
# tracking-loss recovery (preset hkvm_plain: eq. 1 warm-started as written, without the two).
#   sum_i ||r_i(q) - beta h_i||^2 + gamma ||q||^2   (preset hkvm_paper: the paper's solver settings as written)
#   warm-started solves add w ||q - q_prev||^2; every 10 frames a fresh solve, and a basin at least 10 % cheaper
#   is blended to over 100 ms.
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
continuity:             # temporal term of the warm-started solves: a frame's step <= |grad C| / (2 w)
  weight: 0.05          # w [m^2/rad^2], from the eq.-1 gradient at the calibration poses' mirrored optima
recovery:               # tracking-loss recovery
  every_frames: 10      # a fresh solve (cold-start seeds, projected Newton) every 10 frames
  margin_rel: 0.1       # taken when its eq.-1 cost is below 0.9 x the tracked one, in another basin
  blend_s: 0.1          # smoothstep from the tracked to the fresh solution over 100 ms (<= 10 frames)
