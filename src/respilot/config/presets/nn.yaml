# NN baseline (ResPilot paper, section 5 baselines) with the paper's settings. Per robot finger an MLP
# 8 (V rows of the 4 digit angles) -> hidden x layers, ReLU after each -> 2|f| (read as |f| V rows),
# trained full batch on the operator's calibration poses, loss = -mean cosine similarity to the label rows.
method: nn
network:
  epochs: 5000            # full-batch AdamW steps; lower it for a quick demo (e.g. 300)
  lr: 1.0e-3              # AdamW learning rate ...
  lr_after: 1.0e-4        # ... stepped down to this ...
  drop_epoch: 2000        # ... from this epoch on (epochs counted from 0)
  hidden: 256             # neurons per hidden layer
  layers: 4               # hidden layers
  weight_decay: 0.01      # AdamW weight decay: not given in the paper; torch's default
  seed: 0                 # each finger's torch seed derives from this and the finger's name
