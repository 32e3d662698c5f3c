# DexPilot baseline (Handa et al. 2019): HKVM's vectors with pinch projection and collision avoidance.
#   cost = 1/2 sum_i s_i ||r_i(q) - f_i rhat_i||^2 + gamma ||q||^2
method: dexpilot
beta: 1.6               # f = beta d for unprojected vectors (HKVM's scale)
gamma: 0.0025           # weight of ||q||^2 (HKVM's value; the vector term here carries 1/2, HKVM's does not)
vectors:                # (origin, target); roles from the names: finger->thumb = S1, finger->finger = S2, rest "wrist"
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
wrist_weight: 10        # s of the wrist->tip vectors (as dex-retargeting; the paper's s is 1)
projection: true        # pinch projection (S1) and two-pinching-fingers separation (S2)
project_on_m: 0.03      # a finger->thumb vector is projected once the operator's distance is below this ...
project_off_m: 0.05     # ... and released once it is above this (hysteresis; the paper gives no threshold)
eta1_m: 1.0e-4          # robot target length of a projected finger->thumb vector (snap tips together)
eta2_m: 0.03            # robot target length of a finger->finger vector whose fingers both pinch
s1_weight: 200
s2_weight: 400
collision_avoidance: true   # the S2 term; false keeps only the pinch projection (ablation)
s2_max_human_m: null    # extra S2 condition on the operator's finger-finger distance (dex-retargeting: 0.03)
filter_alpha: null      # output low-pass y += alpha (q - y); off: respilot's pipeline filters downstream
solver: newton          # newton (exact Hessian) or slsqp (NLopt LD_SLSQP)
time_budget_ms: 100     # per-frame cap; null for none
cold_start: {seeds: [rest, mid], solvers: [newton, slsqp]}
newton: {decrease_tol: 1.0e-10, gradient_tol: 1.0e-9, max_evals: 30}
slsqp: {ftol_rel: 1.0e-6, xtol_rel: 0.0, max_evals: 200}
human_hand: {length_m: 0.19, breadth_m: 0.085}   # human model for frames that carry only glove angles
