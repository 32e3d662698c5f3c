"""The per-operator calibration file (JSON, versioned, checksummed, written atomically).

Layout (schema 2)::

    {"format": "respilot-calibration", "schema": 2, "respilot": "0.1.0", "created_utc": ...,
     "robot": {"name": ..., "joint_names": [...]},
     "pose_library": {"id": ..., "sha256": ...},
     "operator": {...}, "warnings": [...],
     "settings": {... the Res-GP settings: method, base, labels, anchors, gp ...},
     "samples": [{"pose": id, "active": [...], "glove_angles_rad": [20], "keypoints_palm_m": [[3] x 21] | null,
                  "robot_q_rad": [n], "base_q_rad": [n]}, ...],
     "models": {"resgp": {finger: {...}}, "gp": {finger: {...}} | null},
     "sha256": hex digest of the file's canonical JSON without this key}

Floats are written with full precision (Python's shortest round-trip repr), so the file alone restores
an identical retargeter, and writing a loaded file again gives the same bytes: the GP training data and
hyperparameters and each sample's base configuration are stored, nothing is refitted or recomputed on
load. Schema 1 files (respilot 0.1 before the settings schema: an ``hkvm`` preset, no base
configurations) are read too: their base configurations are recomputed as they were made, one cold
start per pose.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from respilot import __version__
from respilot.calibration.model import Calibration
from respilot.calibration.recording import CalibrationSample
from respilot.config.learned import ResGPConfig
from respilot.config.load import config_to_dict, convert_config
from respilot.errors import CalibrationError, ConfigError
from respilot.hands.robot import RobotHand
from respilot.io.atomic import write_text_atomic
from respilot.residual.gp import GPResidual

__all__ = ["FORMAT", "SCHEMA", "calibration_to_json", "load_calibration", "save_calibration"]

FORMAT = "respilot-calibration"
SCHEMA = 2


def _digest(document: dict[str, Any]) -> str:
    body = {key: value for key, value in document.items() if key != "sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def calibration_to_json(calibration: Calibration) -> dict[str, Any]:
    """The file's JSON document (with its checksum)."""
    document: dict[str, Any] = {
        "format": FORMAT,
        "schema": SCHEMA,
        "respilot": __version__,
        "created_utc": calibration.created_utc,
        "robot": {"name": calibration.hand_name, "joint_names": list(calibration.joint_names)},
        "pose_library": {"id": calibration.library_id, "sha256": calibration.library_digest},
        "operator": calibration.operator,
        "warnings": list(calibration.warnings),
        "settings": json.loads(json.dumps(config_to_dict(calibration.settings))),
        "samples": [
            {
                "pose": s.pose_id,
                "active": list(s.active_fingers),
                "glove_angles_rad": s.glove_angles_rad.tolist(),
                "keypoints_palm_m": None if s.keypoints_palm_m is None else s.keypoints_palm_m.tolist(),
                "robot_q_rad": s.robot_q_rad.tolist(),
                "base_q_rad": base.tolist(),
            }
            for s, base in zip(calibration.samples, calibration.base_q_rad, strict=True)
        ],
        "models": {
            "resgp": calibration.residual.to_json(),
            "gp": None if calibration.direct is None else calibration.direct.to_json(),
        },
    }
    document["sha256"] = _digest(document)
    return document


def save_calibration(calibration: Calibration, path: str | Path) -> None:
    """Write a calibration file atomically (a reader never sees half a file)."""
    write_text_atomic(path, json.dumps(calibration_to_json(calibration), indent=1) + "\n")


def _read_document(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise CalibrationError(f"calibration file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as error:
        raise CalibrationError(f"calibration file {path} cannot be read: {error}") from None
    try:
        document = json.loads(text)
    except json.JSONDecodeError as error:
        raise CalibrationError(f"calibration file {path} is truncated or corrupt (not valid JSON: {error})") from None
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        raise CalibrationError(f"{path} is not a respilot calibration file")
    schema = document.get("schema")
    if not isinstance(schema, int) or schema > SCHEMA:
        raise CalibrationError(
            f"calibration file {path} has schema {schema!r}, newer than this respilot ({__version__}) reads (schema {SCHEMA}); "
            "upgrade respilot"
        )
    if schema < 1:
        raise CalibrationError(f"calibration file {path} has an invalid schema {schema!r}")
    if document.get("sha256") != _digest(document):
        raise CalibrationError(f"calibration file {path} is corrupt: its checksum does not match its contents")
    return document


def _schema1_settings(document: dict[str, Any]) -> dict[str, Any]:
    """Schema 1 kept an HKVM preset and labelled every pose with one cold start: the same as settings."""
    hkvm = dict(document["hkvm"])
    both = hkvm.pop("cold_start_both_solvers", True)
    solver = hkvm.get("solver", "newton")
    hkvm["cold_start"] = {"seeds": ["rest"], "solvers": ["newton", "slsqp"] if both else [solver]}
    hkvm.pop("hand", None)
    models: list[dict[str, Any]] = list(document["models"]["resgp"].values())
    fitter = models[0].get("fitter", "lbfgs") if models else "lbfgs"
    return {"method": "resgp", "base": hkvm, "labels": "cold", "anchors": None, "gp": {"fitter": fitter}}


def load_calibration(path: str | Path, *, hand: RobotHand | None = None) -> Calibration:
    """Read a calibration file; with ``hand``, also check it was made for that robot.

    Raises:
        CalibrationError: missing, truncated or corrupt file, another format, a newer schema, a checksum
            mismatch, malformed settings or models, or (with ``hand``) a calibration for another robot.
    """
    path = Path(path)
    document = _read_document(path)
    schema = document["schema"]
    try:
        raw_settings = document["settings"] if schema >= 2 else _schema1_settings(document)
        settings = convert_config(raw_settings, source=f"{path} settings", expect=ResGPConfig)
        samples = tuple(
            CalibrationSample(
                pose_id=str(s["pose"]),
                glove_angles_rad=np.asarray(s["glove_angles_rad"], dtype=np.float64),
                keypoints_palm_m=None if s["keypoints_palm_m"] is None else np.asarray(s["keypoints_palm_m"], dtype=np.float64),
                robot_q_rad=np.asarray(s["robot_q_rad"], dtype=np.float64),
                active_fingers=tuple(s["active"]),
            )
            for s in document["samples"]
        )
        direct = document["models"].get("gp")
        base_q = np.array([s["base_q_rad"] for s in document["samples"]], dtype=np.float64) if schema >= 2 else None
        calibration = Calibration(
            hand_name=str(document["robot"]["name"]),
            joint_names=tuple(document["robot"]["joint_names"]),
            library_id=str(document["pose_library"]["id"]),
            library_digest=str(document["pose_library"]["sha256"]),
            operator=dict(document["operator"]),
            settings=settings,
            samples=samples,
            base_q_rad=base_q if base_q is not None else np.zeros((len(samples), len(document["robot"]["joint_names"]))),
            residual=GPResidual.from_json(document["models"]["resgp"]),
            direct=None if not direct else GPResidual.from_json(direct),
            created_utc=str(document["created_utc"]),
            warnings=tuple(str(w) for w in document.get("warnings", [])),
        )
    except ConfigError as error:
        raise CalibrationError(f"calibration file {path} has malformed settings: {error}") from None
    except (KeyError, TypeError, ValueError, IndexError) as error:
        raise CalibrationError(f"calibration file {path} is malformed: {error!r}") from None
    if hand is not None:
        calibration.check_hand(hand)
    if base_q is None:
        calibration = _recompute_schema1_labels(calibration, hand)
    return calibration


def _recompute_schema1_labels(calibration: Calibration, hand: RobotHand | None) -> Calibration:
    import dataclasses

    from respilot.calibration.labels import base_labels, labelling_base

    robot = hand if hand is not None else RobotHand.load(calibration.hand_name)
    calibration.check_hand(robot)
    labels = base_labels(calibration.samples, labelling_base(calibration.settings.base, robot), "cold")
    return dataclasses.replace(calibration, base_q_rad=labels.q_rad)
