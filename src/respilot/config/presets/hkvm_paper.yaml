# HKVM exactly as the ResPilot paper runs it: NLopt SLSQP warm-started at the previous output (zero at the
# start), limited to 100 ms per frame and using all of it ("it uses up this entire time budget"): the paper
# gives no tolerance, so none stops the solver before the budget. About 10 frames per second; compare
# preset hkvm (the same cost, solved in about 0.2 ms): respilot bench --only hkvm hkvm_paper
method: hkvm
beta: 1.6
gamma: 0.0025
solver: slsqp
time_budget_ms: 100
cold_start: {seeds: [rest], solvers: [slsqp]}
slsqp: {ftol_rel: 0.0, xtol_rel: 0.0, max_evals: 0}   # no stopping rule but the time budget
human_hand: {length_m: 0.19, breadth_m: 0.085}
continuity: null        # eq. 1 as written: no temporal term ...
recovery: null          # ... and no fresh solves
