# Res-NN baseline: HKVM plus a per-finger MLP residual on its V rows; "the same architecture, trained in
# the same way as the NN retargeter", only its output is added to the base's V rows.
method: resnn
base: hkvm              # a preset name, or the base's settings spelled out
labels: reached         # calibration poses labelled with the base configuration the operator's motion reaches
anchors: {every_frames: 10, tie_rel: 0.02}   # keep the base in the calibrated basin near a calibration pose
network: {epochs: 5000, lr: 1.0e-3, lr_after: 1.0e-4, drop_epoch: 2000, hidden: 256, layers: 4, weight_decay: 0.01, seed: 0}
