"""The per-operator calibration file (JSON, versioned, checksummed, written atomically).

Layout (schema 1)::

    {"format": "respilot-calibration", "schema": 1, "respilot": "0.1.0", "created_utc": ...,
     "robot": {"name": ..., "joint_names": [...]},
     "pose_library": {"id": ..., "sha256": ...},
     "operator": {...}, "warnings": [...], "hkvm": {... HKVM preset ...},
     "samples": [{"pose": id, "active": [...], "glove_angles_rad": [20], "keypoints_palm_m": [[3] x 21] | null,
                  "robot_q_rad": [n]}, ...],
     "models": {"resgp" | "gp": {finger: {"inputs_rad", "targets", "lengthscales_rad", "noise_std",
                "task_cholesky", "mean", "log_marginal_likelihood", "fitter", "fit_seconds"}}},
     "sha256": hex digest of the file's canonical JSON without this key}

Floats are written with full precision (Python's shortest round-trip repr), so the file alone restores
an identical retargeter: the GP training data and hyperparameters are stored, nothing is refitted or
recomputed on load. The raw pairs are kept so a calibration can be refitted later.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from respilot import __version__
from respilot.calibration.model import Calibration, FingerModel
from respilot.calibration.recording import CalibrationSample
from respilot.errors import CalibrationError
from respilot.gp.icm import IcmParameters
from respilot.hands.robot import RobotHand
from respilot.io.atomic import write_text_atomic

FORMAT = "respilot-calibration"
SCHEMA = 1


def _model_to_json(model: FingerModel) -> dict[str, Any]:
    p = model.parameters
    return {
        "inputs_rad": model.inputs_rad.tolist(),
        "targets": model.targets.tolist(),
        "lengthscales_rad": p.lengthscales_rad.tolist(),
        "noise_std": p.noise_std,
        "task_cholesky": p.task_cholesky.tolist(),
        "mean": None if p.mean is None else p.mean.tolist(),
        "log_marginal_likelihood": model.log_marginal_likelihood,
        "fitter": model.fitter,
        "fit_seconds": model.fit_seconds,
    }


def _model_from_json(finger: str, raw: dict[str, Any]) -> FingerModel:
    parameters = IcmParameters(
        lengthscales_rad=np.asarray(raw["lengthscales_rad"], dtype=np.float64),
        noise_std=float(raw["noise_std"]),
        task_cholesky=np.asarray(raw["task_cholesky"], dtype=np.float64),
        mean=None if raw["mean"] is None else np.asarray(raw["mean"], dtype=np.float64),
    )
    return FingerModel(
        finger=finger,
        inputs_rad=np.asarray(raw["inputs_rad"], dtype=np.float64),
        targets=np.asarray(raw["targets"], dtype=np.float64),
        parameters=parameters,
        log_marginal_likelihood=float(raw["log_marginal_likelihood"]),
        fitter=str(raw["fitter"]),
        fit_seconds=float(raw["fit_seconds"]),
    )


def _digest(document: dict[str, Any]) -> str:
    body = {key: value for key, value in document.items() if key != "sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def calibration_to_json(calibration: Calibration) -> dict[str, Any]:
    document: dict[str, Any] = {
        "format": FORMAT,
        "schema": SCHEMA,
        "respilot": __version__,
        "created_utc": calibration.created_utc,
        "robot": {"name": calibration.hand_name, "joint_names": list(calibration.joint_names)},
        "pose_library": {"id": calibration.library_id, "sha256": calibration.library_digest},
        "operator": calibration.operator,
        "warnings": list(calibration.warnings),
        "hkvm": calibration.hkvm,
        "samples": [
            {
                "pose": s.pose_id,
                "active": list(s.active_fingers),
                "glove_angles_rad": s.glove_angles_rad.tolist(),
                "keypoints_palm_m": None if s.keypoints_palm_m is None else s.keypoints_palm_m.tolist(),
                "robot_q_rad": s.robot_q_rad.tolist(),
            }
            for s in calibration.samples
        ],
        "models": {
            "resgp": {finger: _model_to_json(m) for finger, m in calibration.residual.items()},
            "gp": {finger: _model_to_json(m) for finger, m in calibration.direct.items()},
        },
    }
    document["sha256"] = _digest(document)
    return document


def save_calibration(calibration: Calibration, path: str | Path) -> None:
    """Write a calibration file atomically (a reader never sees half a file)."""
    write_text_atomic(path, json.dumps(calibration_to_json(calibration), indent=1) + "\n")


def load_calibration(path: str | Path, *, hand: RobotHand | None = None) -> Calibration:
    """Read a calibration file; with ``hand``, also check it was made for that robot.

    Raises:
        CalibrationError: missing, truncated or corrupt file, another format, a newer schema, a checksum
            mismatch, or (with ``hand``) a calibration for another robot.
    """
    path = Path(path)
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
    try:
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
        calibration = Calibration(
            hand_name=str(document["robot"]["name"]),
            joint_names=tuple(document["robot"]["joint_names"]),
            library_id=str(document["pose_library"]["id"]),
            library_digest=str(document["pose_library"]["sha256"]),
            operator=dict(document["operator"]),
            hkvm=dict(document["hkvm"]),
            samples=samples,
            residual={f: _model_from_json(f, m) for f, m in document["models"]["resgp"].items()},
            direct={f: _model_from_json(f, m) for f, m in document["models"]["gp"].items()},
            created_utc=str(document["created_utc"]),
            warnings=tuple(str(w) for w in document.get("warnings", [])),
        )
    except (KeyError, TypeError, ValueError) as error:
        raise CalibrationError(f"calibration file {path} is malformed: {error!r}") from None
    if hand is not None:
        calibration.check_hand(hand)
    return calibration
