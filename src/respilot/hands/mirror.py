"""Left robot hands as mirror images of right ones: the reflection itself and a URDF written from it.

Where it sits: beside :mod:`respilot.hands.robot`, on the robot side of the data path. Respilot works in one
canonical palm frame that looks like a right hand's (+x palm normal, +y toward the thumb, +z toward the
fingers, :mod:`respilot.frames`). A left hand's URDF palm frame is the mirror image of a right one's: +x palm
normal and +z toward the fingers as before, but the thumb toward -y. :data:`LEFT_FROM_RIGHT` (y -> -y) maps
one into the other, both ways; :class:`~respilot.hands.robot.RobotHand` applies it to a ``side: left`` hand's
keypoints and Jacobians, so that every retargeter, constraint and calibration sees a right-looking hand.

:func:`mirror_urdf` writes a left hand's URDF from a right hand's by reflecting it across the palm's
lateral plane (the x-z plane of the root link): every origin ``xyz`` -> (x, -y, z), every ``rpy`` -> (-r, p, -y)
(the conjugate M R M of the rotation, exact in the decimal text), every joint axis a -> -M a (an axis is a
pseudovector: the reflected rotation turns the other way about the reflected axis) and inertia products
ixy, iyz negated. With these axes the same configuration q puts the left hand in the exact mirror image
of the right hand's pose, and its canonical keypoints equal the right hand's.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ElementTree

import numpy as np
from numpy.typing import NDArray

from respilot.errors import ModelError

__all__ = ["LEFT_FROM_RIGHT", "mirror_points", "mirror_urdf"]

LEFT_FROM_RIGHT: NDArray[np.float64] = np.diag([1.0, -1.0, 1.0])
"""The reflection across the palm's lateral (x-z) plane; its own inverse."""
LEFT_FROM_RIGHT.flags.writeable = False


def mirror_points(points_m: object) -> NDArray[np.float64]:
    """(..., 3) points reflected across the palm's lateral plane (y negated), a new array."""
    out = np.array(points_m, dtype=np.float64)
    if out.shape[-1:] != (3,):
        raise ModelError(f"points to mirror must have shape (..., 3), got {out.shape}")
    out[..., 1] *= -1.0
    return out


def _negate(number: str) -> str:
    """A decimal number's negation as text, exactly (no float round trip); zero stays ``0``."""
    if float(number) == 0.0:
        return number.lstrip("+-")
    if number.startswith("-"):
        return number[1:]
    return "-" + number.lstrip("+")


def _mirror_triple(text: str, negate: tuple[bool, bool, bool], where: str) -> str:
    parts = text.split()
    if len(parts) != 3:
        raise ModelError(f"{where}: expected three numbers, got {text!r}")
    try:
        [float(p) for p in parts]
    except ValueError:
        raise ModelError(f"{where}: expected three numbers, got {text!r}") from None
    return " ".join(_negate(p) if flip else p for p, flip in zip(parts, negate, strict=True))


def _mirror_attribute(body: str, attribute: str, negate: tuple[bool, bool, bool], where: str) -> str:
    """An element's attribute text with one three-number attribute mirrored."""

    def replace(match: re.Match[str]) -> str:
        return match.group(1) + _mirror_triple(match.group(2), negate, where) + match.group(3)

    return re.sub(rf'(\b{attribute}=")([^"]*)(")', replace, body)


_XYZ = (False, True, False)  # a position: y negated
_RPY = (True, False, True)  # a rotation R = Rz(yaw) Ry(pitch) Rx(roll): M R M = Rz(-yaw) Ry(pitch) Rx(-roll)
_AXIS = (True, False, True)  # a rotation axis a: -M a
_ATTRIBUTES = {"origin": (("xyz", _XYZ), ("rpy", _RPY)), "axis": (("xyz", _AXIS),)}


def mirror_urdf(urdf_text: str, *, name: str, note: str = "") -> str:
    """A URDF's mirror image across its palm's lateral plane, as URDF text (see the module docstring).

    Only the numbers change (the robot is renamed ``name``, the comments before ``<robot>`` are replaced by
    the lines of ``note``): attribute order and layout stay as in the source, so the two files can be
    compared line by line. Meshes are not mirrored: a URDF whose
    links carry meshes needs mirrored mesh files, which this function refuses to pretend it made.

    Raises:
        ModelError: the text is not a URDF, has meshes, or an origin/axis/inertia that is not three numbers.
    """
    try:
        root = ElementTree.fromstring(urdf_text)
    except ElementTree.ParseError as error:
        raise ModelError(f"cannot mirror: not valid URDF XML ({error})") from None
    if root.tag != "robot":
        raise ModelError(f"cannot mirror: the root element is <{root.tag}>, not <robot>")
    if root.find(".//mesh") is not None:
        raise ModelError("cannot mirror a URDF with meshes (mirrored meshes are not made here); use primitive shapes")

    def element(match: re.Match[str]) -> str:
        tag, body = match.group(1), match.group(2)
        for attribute, negate in _ATTRIBUTES.get(tag, ()):
            body = _mirror_attribute(body, attribute, negate, f"<{tag} {attribute}>")
        if tag == "inertia":
            body = re.sub(r'(\bi(?:xy|yz)=")([^"]*)(")', lambda m: m.group(1) + _negate(m.group(2)) + m.group(3), body)
        elif tag == "robot":
            body = re.sub(r'(\bname=")([^"]*)(")', lambda m: m.group(1) + name + m.group(3), body)
        return f"<{tag}{body}>"

    mirrored = re.sub(r"<(origin|axis|inertia|robot)\b([^>]*)>", element, urdf_text)
    # The source's header comments describe the source: replaced by ``note``.
    start = mirrored.index("<robot")
    head = re.sub(r"<!--.*?-->\s*", "", mirrored[:start], flags=re.DOTALL)
    comments = "".join(f"<!-- {line} -->\n" for line in note.splitlines() if line.strip())
    return head + comments + mirrored[start:]
