# Res-GP exactly as the ResPilot paper describes it: HKVM solved by SLSQP within a 100 ms budget
# (preset hkvm_paper), each calibration pose labelled by one solve, no basin anchoring, and each finger's
# GP fitted by Adam (lr 0.01, 3000 epochs) from a random start without respilot's extra parameter bounds.
method: resgp
base: hkvm_paper
labels: cold
anchors: null
gp: {fitter: adam, adam_learning_rate: 0.01, adam_epochs: 3000, bounded: false, seed: 0}
