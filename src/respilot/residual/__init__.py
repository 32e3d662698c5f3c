"""Residual models: per robot finger, the operator's digit angles in, V rows out (:class:`ResidualModel`).

In the data path they sit after a base retargeter: q_d[f] = a(V(q_base[f]) + rows_f). The GP model is the
ResPilot method's; the NN model is the Res-NN baseline's. Fitting happens in the calibration (which builds
these from recorded poses); the models and their serialisation live here. Torch is needed only to train
the NN models (:mod:`respilot.residual.nn_training`).
"""

from respilot.residual.gp import FingerGP, GPResidual, fit_finger_gp
from respilot.residual.model import ResidualModel, digit_index
from respilot.residual.nn import FingerNetwork, NNResidual, network_inputs

__all__ = [
    "FingerGP",
    "FingerNetwork",
    "GPResidual",
    "NNResidual",
    "ResidualModel",
    "digit_index",
    "fit_finger_gp",
    "network_inputs",
]
