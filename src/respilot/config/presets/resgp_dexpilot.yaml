# The residual GP on another base: DexPilot (the paper: the residual "can be added onto many different
# base retargeters"). Calibrate with this preset; the residuals are then relative to DexPilot's outputs.
method: resgp
base: dexpilot
labels: reached
anchors: {every_frames: 10, tie_rel: 0.02}
gp: {fitter: lbfgs, restarts: 5, bounded: true, seed: 0}
