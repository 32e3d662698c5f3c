"""Exact multi-task (ICM) Gaussian processes on joint angles: the residual learner of Res-GP.

``representation`` has the paper's V(q) = [cos q, sin q] rows and their inverse a(); ``kernel`` the
wrapped-angle kernel of paper eq. 2; ``icm`` the exact GP with task covariance K_t, its log marginal
likelihood (paper eq. 4) with analytic gradients, two fitters and the cached posterior mean.
"""

from respilot.gp.icm import IcmGP, IcmParameters, fit_adam, fit_lbfgs
from respilot.gp.kernel import angle_kernel, wrapped_difference
from respilot.gp.representation import angles_from_rows, rows_from_angles

__all__ = [
    "IcmGP",
    "IcmParameters",
    "angle_kernel",
    "angles_from_rows",
    "fit_adam",
    "fit_lbfgs",
    "rows_from_angles",
    "wrapped_difference",
]
