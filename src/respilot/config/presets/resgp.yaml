# Res-GP (the ResPilot method): HKVM plus one residual ICM GP per finger, with respilot's defaults.
# preset resgp_paper: the paper's settings as written; preset resgp_dexpilot: the residual on DexPilot.
method: resgp
base: hkvm              # a preset name, or the base's settings spelled out
labels: reached         # each calibration pose labelled with the base configuration the operator's motion
                        # reaches (lowest cost of a cold start and of paths from an open hand and a fist);
                        # cold: one cold start per pose, as the paper describes
anchors:                # near a calibration pose, keep the base in the basin that pose was labelled in
  every_frames: 10      # check every 10 frames and whenever the nearest calibration pose changes
  tie_rel: 0.02       # prefer the calibrated basin when its cost is within 2 % of the warm start's
gp:
  fitter: lbfgs         # exact marginal likelihood, L-BFGS-B with 5 restarts (about 1 s per operator)
  restarts: 5
  bounded: true         # lengthscales 0.2-20 rad, noise std 1e-4 - 0.05
  seed: 0
