"""The Wrench task's scripted operator: the practised lift poses, the squeeze and the keyframes.

Where it sits in the data path: the glove side of :mod:`respilot.sim.tasks.wrench` (its ``script()``), played by
the synthetic operator into the glove source. How the script was made and what each step does: the task's module
docstring and ``docs/simulation.md`` ("Wrench").
"""

from __future__ import annotations

from respilot.sim.script import OperatorScript, blend, pose, shifted, with_channels

__all__ = ["LIFT_HEIGHTS_MM", "LIFT_POSES_DEG", "SQUEEZE_DEG", "SQUEEZE_S", "wrench_script"]

LIFT_POSES_DEG: tuple[dict[str, float], ...] = (
    {
        "thumb_cmc_spread": 42,
        "thumb_cmc_flex": 32,
        "thumb_mcp_flex": 66,
        "thumb_ip_flex": 68,
        "middle_mcp_spread": -8,
        "middle_mcp_flex": 23,
        "middle_pip_flex": 75,
        "middle_dip_flex": 64,
    },
    {
        "thumb_cmc_spread": 60,
        "thumb_cmc_flex": 35,
        "thumb_mcp_flex": 76,
        "thumb_ip_flex": 63,
        "middle_mcp_spread": -5,
        "middle_mcp_flex": 20,
        "middle_pip_flex": 79,
        "middle_dip_flex": 61,
    },
    {
        "thumb_cmc_spread": 60,
        "thumb_cmc_flex": 35,
        "thumb_mcp_flex": 80,
        "thumb_ip_flex": 76,
        "middle_mcp_spread": -8,
        "middle_mcp_flex": 19,
        "middle_pip_flex": 83,
        "middle_dip_flex": 60,
    },
    {
        "thumb_cmc_spread": 12,
        "thumb_cmc_flex": 9,
        "thumb_mcp_flex": 77,
        "thumb_ip_flex": 80,
        "middle_mcp_spread": -8,
        "middle_mcp_flex": 19,
        "middle_pip_flex": 86,
        "middle_dip_flex": 62,
    },
    {
        "thumb_cmc_spread": 5,
        "thumb_cmc_flex": 4,
        "thumb_mcp_flex": 80,
        "thumb_ip_flex": 80,
        "middle_mcp_spread": -8,
        "middle_mcp_flex": 20,
        "middle_pip_flex": 89,
        "middle_dip_flex": 63,
    },
    {
        "thumb_cmc_spread": -1,
        "thumb_cmc_flex": 0,
        "thumb_mcp_flex": 80,
        "thumb_ip_flex": 80,
        "middle_mcp_spread": -8,
        "middle_mcp_flex": 24,
        "middle_pip_flex": 92,
        "middle_dip_flex": 66,
    },
    {
        "thumb_cmc_spread": -6,
        "thumb_cmc_flex": -4,
        "thumb_mcp_flex": 80,
        "thumb_ip_flex": 80,
        "middle_mcp_spread": 1,
        "middle_mcp_flex": 35,
        "middle_pip_flex": 100,
        "middle_dip_flex": 71,
    },
    {
        "thumb_cmc_spread": -30,
        "thumb_cmc_flex": -12,
        "thumb_mcp_flex": 74,
        "thumb_ip_flex": 74,
        "middle_mcp_spread": 1,
        "middle_mcp_flex": 34,
        "middle_pip_flex": 100,
        "middle_dip_flex": 80,
    },
)
"""The thumb-middle pinch from the table (first) to under the palm (last): glove channels [deg] set on calibration
pose ``pinch_middle_far``. The operator practised them on the Res-GP hand so that both tips rise straight up, level,
about 40 mm apart, through the fingertip heights of :data:`LIFT_HEIGHTS_MM`. They were found by solving, per height, for
the glove angles whose Res-GP output puts the two tips there (the operator's practice, done numerically). The script
plays them with the squeeze (:data:`SQUEEZE_DEG`) on top."""


LIFT_HEIGHTS_MM = (34, 42, 52, 62, 72, 82, 92, 100)
"""The fingertip heights above the world origin [mm] the lift poses reach on the Res-GP hand."""


SQUEEZE_DEG = {"middle_mcp_flex": 28.0, "middle_dip_flex": 10.0}
"""How much further the operator curls the middle finger [deg] to squeeze the handle, from the squeeze on (the lift
poses are then played with it): the operator's thumb and middle fingertips 34 mm apart, as round a 14 mm grip."""
SQUEEZE_S = 1.5
"""How long the operator takes to squeeze and hold it before lifting [s]."""


def wrench_script() -> OperatorScript:
    """The Wrench task's scripted operator (how it was made: :mod:`respilot.sim.tasks.wrench`)."""
    open_hand = pose("flat")
    base, fist = pose("pinch_middle_far"), pose("fist")
    practised = [with_channels(base, p) for p in LIFT_POSES_DEG]
    path = [shifted(p, SQUEEZE_DEG) for p in practised]
    top, bottom = practised[-1], shifted(practised[0], {"middle_mcp_flex": -2.0})
    squeezed = shifted(bottom, SQUEEZE_DEG)
    middle_down = top.copy()
    middle_down[8:12] = bottom[8:12]
    middle_ahead = shifted(middle_down, {"middle_mcp_flex": -20.0, "middle_pip_flex": 15.0, "middle_dip_flex": 7.5})
    held = path[-1]
    wrap = held.copy()
    wrap[4:8] = blend(held, fist, 0.9)[4:8]
    wrap[12:20] = blend(held, fist, 0.9)[12:20]
    fist_all = wrap.copy()
    fist_all[8:12] = blend(held, fist, 0.9)[8:12]
    steps = [
        (0.0, open_hand, "open hand"),
        (2.5, middle_ahead, "middle curled above the far side of the handle, thumb up"),
        (1.0, middle_down, "middle comes down beside the handle"),
        (1.5, bottom, "thumb comes down: the pinch closes on the handle"),
        (SQUEEZE_S, squeezed, "squeeze: the middle curls further, the tips 34 mm apart"),
        *[(0.4, shape, f"lift to {height} mm") for shape, height in zip(path[1:], LIFT_HEIGHTS_MM[1:], strict=True)],
        (1.0, wrap, "index and ring wrap the handle"),
        (1.5, fist_all, "middle wraps too: power grasp"),
        (2.0, fist_all, "hold"),
    ]
    pedal = [(5.8, "middle"), (12.0, "middle")]
    notes = (
        "Middle finger down beside the handle's far side, thumb waiting above; thumb down on the near side; the "
        "operator squeezes (middle curled further) and the middle pedal goes on (the thumb-middle constraint squeezes "
        "the grip); the pinch lifted straight up in seven practised steps to under the palm; index and ring wrap the "
        "handle; pedal off and the middle wraps too; hold. Authored "
        "against Res-GP watching rendered frames, the fingertip heights and the wrench's pose."
    )
    return OperatorScript.build(steps, pedal, notes=notes, tail_s=1.0)
