"""The NN and Res-NN baselines (``respilot.retarget.neural``): training, the numpy forward pass, presets.

The paper trains 5000 epochs (lr stepped down after epoch 2000), about 5-10 s per finger here; to keep
this file fast the retargeters are trained 1000 epochs with the step at epoch 400, which on this
calibration reaches a loss below -0.99999 and reproduces the labels within 0.02 rad (worst of three
seeds, both methods). Skipped unless the optional ``learning`` extra (torch) is installed.
"""

from __future__ import annotations

import itertools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from respilot.calibration.fit import calibrate
from respilot.calibration.model import Calibration
from respilot.calibration.operator import SyntheticOperator
from respilot.calibration.poses import PoseLibrary, load_pose_library
from respilot.errors import ConfigError
from respilot.frames import HandFrame
from respilot.glove import HUMAN_RANGE_RAD, RANGE_MARGIN_RAD
from respilot.gp.representation import angles_from_rows
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.retarget.base import Status
from respilot.retarget.neural import (
    TORCH_MISSING,
    FingerNetwork,
    NNConfig,
    NNRetargeter,
    ResNNRetargeter,
    finger_seed,
    network_inputs,
    train_finger_network,
    train_finger_networks,
)

torch = pytest.importorskip("torch")

QUICK = NNConfig.from_preset("nn").with_(epochs=1000, drop_epoch=400)
LABEL_TOL_RAD = 0.05


def wrapped(a: np.ndarray) -> np.ndarray:
    return np.abs(np.angle(np.exp(1j * a)))


@pytest.fixture(scope="module")
def hand() -> RobotHand:
    return RobotHand.load("allegro_right")


@pytest.fixture(scope="module")
def library(hand: RobotHand) -> PoseLibrary:
    return load_pose_library(hand=hand)


@pytest.fixture(scope="module")
def calibration(hand: RobotHand, library: PoseLibrary) -> Calibration:
    samples = SyntheticOperator().calibrate(library)
    return calibrate(samples, hand, library, operator={"name": "t"}, direct_gp=False)


@pytest.fixture(scope="module")
def nn(hand: RobotHand, calibration: Calibration) -> NNRetargeter:
    return NNRetargeter(hand, calibration, QUICK)


@pytest.fixture(scope="module")
def resnn(hand: RobotHand, calibration: Calibration) -> ResNNRetargeter:
    return ResNNRetargeter(hand, calibration, QUICK)


@pytest.fixture(scope="module")
def thumb_training(nn: NNRetargeter) -> tuple[dict, float, float]:
    data = nn.datasets["thumb"]
    return train_finger_network(data.inputs_rad, data.label_targets, None, QUICK.with_(epochs=300), seed=7)


# ------------------------------------------------------------------------------------------ presets
def test_the_preset_has_the_papers_settings() -> None:
    config = NNConfig.from_preset("nn")
    assert config == NNConfig()
    assert (config.epochs, config.lr, config.lr_after, config.drop_epoch) == (5000, 1e-3, 1e-4, 2000)
    assert (config.hidden, config.layers) == (256, 4)
    assert NNConfig.from_dict(config.to_dict()) == config
    assert NNConfig.from_dict({"method": "resnn", "epochs": 300}).epochs == 300


def test_preset_files_and_errors(tmp_path: Path) -> None:
    path = tmp_path / "quick.yaml"
    path.write_text("method: nn\nepochs: 300\nlr: 2.0e-3\n")
    assert NNConfig.from_yaml(path) == NNConfig(epochs=300, lr=2e-3)
    with pytest.raises(ConfigError, match="unknown keys"):
        NNConfig.from_dict({"epoch": 300})
    with pytest.raises(ConfigError, match="not one of"):
        NNConfig.from_dict({"method": "hkvm"})
    with pytest.raises(ConfigError, match="epochs"):
        NNConfig.from_dict({"epochs": 1.5})
    with pytest.raises(ConfigError, match="lr"):
        NNConfig(lr=0.0)


# ----------------------------------------------------------------------------------------- training
def test_training_reaches_a_perfect_loss(nn: NNRetargeter, resnn: ResNNRetargeter) -> None:
    for retargeter in (nn, resnn):
        assert set(retargeter.training) == {"thumb", "index", "middle", "ring"}
        for finger, training in retargeter.training.items():
            assert training.final_loss < -0.9999, (retargeter.name, finger, training)
            assert training.final_loss >= -1.0 - 1e-6
            assert training.epochs == QUICK.epochs and training.seconds > 0
            assert training.n_poses == len(retargeter.datasets[finger].pose_ids)


def test_nn_reproduces_its_training_labels(nn: NNRetargeter, calibration: Calibration) -> None:
    samples = calibration.samples
    q = nn.configuration(np.stack([s.glove_angles_rad for s in samples]))
    for finger, joints in zip(nn.fingers, nn.joint_slices, strict=True):
        rows = [i for i, s in enumerate(samples) if finger in s.active_fingers]
        labels = np.stack([samples[i].robot_q_rad[joints] for i in rows])
        assert wrapped(q[rows, joints] - labels).max() < LABEL_TOL_RAD, finger


def test_resnn_reproduces_its_training_labels(resnn: ResNNRetargeter) -> None:
    for finger, joints in zip(resnn.fingers, resnn.joint_slices, strict=True):
        data = resnn.datasets[finger]
        m = len(data.pose_ids)
        glove = np.zeros((m, 20))
        glove[:, resnn.digit_slices[resnn.fingers.index(finger)]] = data.inputs_rad
        base = angles_from_rows((data.label_targets - data.residual_targets).reshape(m, -1, 2))
        q_base = np.zeros((m, resnn.hand.n_joints))
        q_base[:, joints] = base
        q = resnn.residual_configuration(q_base, glove)[:, joints]
        labels = angles_from_rows(data.label_targets.reshape(m, -1, 2))
        assert wrapped(q - labels).max() < LABEL_TOL_RAD, finger


def test_training_is_deterministic_and_leaves_torch_as_it_was(nn: NNRetargeter, thumb_training: tuple) -> None:
    data = nn.datasets["thumb"]
    threads = torch.get_num_threads()
    rng_state = torch.random.get_rng_state()
    torch.set_num_threads(2)
    try:
        state, loss, _ = train_finger_network(data.inputs_rad, data.label_targets, None, QUICK.with_(epochs=300), seed=7)
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(threads)
    assert torch.equal(torch.random.get_rng_state(), rng_state)
    first, first_loss, _ = thumb_training
    assert list(state) == list(first)
    for key in state:
        assert torch.equal(state[key], first[key]), key
    assert loss == first_loss
    other, _, _ = train_finger_network(data.inputs_rad, data.label_targets, None, QUICK.with_(epochs=1), seed=8)
    assert not torch.equal(other["0.weight"], first["0.weight"])
    assert finger_seed(0, "thumb") != finger_seed(0, "index") != finger_seed(1, "index")


def test_numpy_forward_equals_torch(thumb_training: tuple, rng: np.random.Generator) -> None:
    state = thumb_training[0]
    widths = [8, 256, 256, 256, 256, 8]
    layers: list = []
    for n_in, n_out in itertools.pairwise(widths):
        layers += [torch.nn.Linear(n_in, n_out), torch.nn.ReLU()]
    network = torch.nn.Sequential(*layers[:-1])  # no ReLU after the output layer
    network.load_state_dict(state)
    x = network_inputs(rng.uniform(-np.pi, np.pi, size=(64, 4)))
    with torch.no_grad():
        expected = network(torch.tensor(x, dtype=torch.float32)).numpy()
    numpy_network = FingerNetwork.from_state(state)
    assert [w.shape for w in numpy_network.weights] == [(8, 256), (256, 256), (256, 256), (256, 256), (256, 8)]
    np.testing.assert_allclose(numpy_network(x), expected, atol=1e-5, rtol=0)
    np.testing.assert_allclose(numpy_network(x[0]), expected[0], atol=1e-5, rtol=0)


def test_the_residual_network_learns_on_top_of_the_base(nn: NNRetargeter) -> None:
    data = nn.datasets["index"]
    base = data.label_targets - data.residual_targets
    config = QUICK.with_(epochs=300)
    _, direct_loss, _ = train_finger_network(data.inputs_rad, data.label_targets, None, config.with_(epochs=1), seed=3)
    _, residual_loss, _ = train_finger_network(data.inputs_rad, data.label_targets, base, config.with_(epochs=1), seed=3)
    # after one step the direct net is still near random, the residual net is near HKVM (already close)
    assert residual_loss < direct_loss
    assert residual_loss < -0.9


# ---------------------------------------------------------------------------------------- retarget
def test_outputs_are_finite_and_within_limits(
    nn: NNRetargeter, resnn: ResNNRetargeter, hand: RobotHand, rng: np.random.Generator
) -> None:
    # the whole accepted input range: the human range of motion plus the glove's tolerance
    margin = 0.99 * RANGE_MARGIN_RAD
    angles = rng.uniform(HUMAN_RANGE_RAD[:, 0] - margin, HUMAN_RANGE_RAD[:, 1] + margin, size=(40, 20))
    human = HumanHand()
    for retargeter in (nn, resnn):
        retargeter.reset()
        for i, a in enumerate(angles):
            frame = HandFrame(0.01 * i, a, None) if i % 4 else HandFrame(0.01 * i, None, human.keypoints(a))
            result = retargeter.retarget(frame)
            assert np.isfinite(result.q).all()
            assert (result.q >= hand.lower_rad).all() and (result.q <= hand.upper_rad).all()
            assert result.time_ms > 0
        retargeter.reset()


def test_a_non_finite_network_holds_the_previous_output(hand: RobotHand, calibration: Calibration) -> None:
    retargeter = NNRetargeter(hand, calibration, QUICK.with_(epochs=1))
    frame = HandFrame(0.0, calibration.samples[0].glove_angles_rad, None)
    first = retargeter.retarget(frame)
    retargeter.networks["index"].biases[-1][:] = np.nan
    held = retargeter.retarget(frame)
    assert held.status is Status.HELD and "non-finite" in held.message
    np.testing.assert_array_equal(held.q, first.q)


def test_without_torch_the_module_imports_and_says_what_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "torch", None)
    with pytest.raises(ConfigError, match=r"pip install 'respilot\[learning\]'"):
        train_finger_network(np.zeros((3, 4)), np.ones((3, 8)), None, NNConfig(epochs=1))
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "import respilot.retarget.neural as n\n"
        "assert n.NNConfig.from_preset('nn').epochs == 5000\n"
        "try:\n"
        "    n.train_finger_network([[0.0] * 4] * 3, [[1.0, 0.0] * 4] * 3, None, n.NNConfig(epochs=1))\n"
        "except n.ConfigError as error:\n"
        "    print(error)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == TORCH_MISSING


def test_fingers_trained_together_train_as_alone(nn: NNRetargeter) -> None:
    # Batched training (one graph for all fingers, padded to the largest pose count) must give each
    # finger the network it would get alone: same seeded start, same AdamW steps (up to float rounding).
    config = QUICK.with_(epochs=200, drop_epoch=120)
    jobs = []
    for finger, residual in (("thumb", False), ("index", False), ("ring", True)):  # 20, 13 and 12 poses
        data = nn.datasets[finger]
        base = data.label_targets - data.residual_targets if residual else None
        jobs.append((data.inputs_rad, data.label_targets, base, 11 + len(jobs)))
    together = train_finger_networks(jobs, config)
    for job, (state, loss, _) in zip(jobs, together, strict=True):
        alone, alone_loss, _ = train_finger_network(job[0], job[1], job[2], config, seed=job[3])
        assert list(state) == list(alone)
        assert loss == pytest.approx(alone_loss, abs=1e-5)
        for key in state:
            np.testing.assert_allclose(state[key].numpy(), alone[key].numpy(), atol=2e-4)
