"""The NN and Res-NN baselines: the settings, training (``respilot.residual.nn_training``), the numpy networks
(``respilot.residual.nn``) and the retargeters the factory builds from a calibration.

The paper trains 5000 epochs (lr stepped down after epoch 2000); to keep this file fast the retargeters
are trained 300 epochs with the step at epoch 120 (``respilot.factory.with_epochs``). On this calibration
that reaches a loss below -0.998 for every finger; the direct NN then reproduces its labels within about
0.16 rad (median 0.05 rad, against 1.2 rad untrained), Res-NN, which starts from the base, within about
0.05 rad (median 0.003 rad). Skipped unless the optional ``learning`` extra
(torch) is installed.
"""

from __future__ import annotations

import itertools
import subprocess
import sys
from pathlib import Path

import msgspec
import numpy as np
import pytest

from respilot.calibration.dataset import FingerDataset, build_datasets
from respilot.calibration.fit import calibrate
from respilot.calibration.labels import base_labels
from respilot.calibration.model import Calibration
from respilot.calibration.operator import SyntheticOperator
from respilot.calibration.poses import PoseLibrary, load_pose_library
from respilot.config import (
    AnchorOptions,
    NNConfig,
    NNTraining,
    ResNNConfig,
    config_to_dict,
    convert_config,
    load_config,
    validated,
)
from respilot.errors import ConfigError, InvalidInputError
from respilot.factory import build_retargeter, with_epochs
from respilot.frames import HandFrame
from respilot.glove import HUMAN_RANGE_RAD, N_GLOVE_ANGLES, RANGE_MARGIN_RAD
from respilot.gp.representation import angles_from_rows
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.residual.nn import FingerNetwork, NNResidual, network_inputs
from respilot.residual.nn_training import (
    TORCH_MISSING,
    finger_seed,
    train_finger_network,
    train_finger_networks,
    train_residual,
)
from respilot.retarget.base import Status
from respilot.retarget.hkvm import HKVMRetargeter
from respilot.retarget.learned import LearnedRetargeter
from respilot.retarget.residual import ResidualRetargeter

torch = pytest.importorskip("torch")

EPOCHS = 300
QUICK = with_epochs(load_config("nn"), EPOCHS)
QUICK_RES = with_epochs(load_config("resnn"), EPOCHS)
NN_LABEL_TOL_RAD = 0.25
RESNN_LABEL_TOL_RAD = 0.1


def wrapped(a: np.ndarray) -> np.ndarray:
    return np.abs(np.angle(np.exp(1j * a)))


def network(config: NNConfig | ResNNConfig, **changes: int) -> NNTraining:
    """The training settings of ``config`` with some changed."""
    return msgspec.structs.replace(config.network, **changes)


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
def datasets(hand: RobotHand, calibration: Calibration) -> dict[str, FingerDataset]:
    return build_datasets(calibration.samples, calibration.base_q_rad, hand)


@pytest.fixture(scope="module")
def nn(hand: RobotHand, calibration: Calibration) -> LearnedRetargeter:
    retargeter = build_retargeter(QUICK, hand, calibration=calibration)
    assert isinstance(retargeter, LearnedRetargeter)
    return retargeter


@pytest.fixture(scope="module")
def resnn(hand: RobotHand, calibration: Calibration) -> ResidualRetargeter:
    retargeter = build_retargeter(QUICK_RES, hand, calibration=calibration)
    assert isinstance(retargeter, ResidualRetargeter)
    return retargeter


@pytest.fixture(scope="module")
def thumb_training(datasets: dict[str, FingerDataset]) -> tuple[dict, float, float]:
    data = datasets["thumb"]
    return train_finger_network(data.inputs_rad, data.label_targets, None, QUICK.network, seed=7)


# ------------------------------------------------------------------------------------------ settings
def test_the_presets_have_the_papers_settings() -> None:
    config = load_config("nn")
    assert config == NNConfig() and config.network == NNTraining()
    paper = config.network
    assert (paper.epochs, paper.lr, paper.lr_after, paper.drop_epoch) == (5000, 1e-3, 1e-4, 2000)
    assert (paper.hidden, paper.layers, paper.weight_decay, paper.seed) == (256, 4, 0.01, 0)
    residual = load_config("resnn")
    assert isinstance(residual, ResNNConfig) and residual.network == paper
    assert residual.base == load_config("hkvm")  # "base: hkvm" names the preset
    assert (residual.labels, residual.anchors) == ("reached", AnchorOptions())
    for settings in (config, residual):
        assert convert_config(config_to_dict(settings)) == settings


def test_with_epochs_moves_the_learning_rate_step() -> None:
    assert QUICK.network == network(load_config("nn"), epochs=300, drop_epoch=120)
    assert QUICK_RES == msgspec.structs.replace(
        load_config("resnn"), network=network(load_config("resnn"), epochs=300, drop_epoch=120)
    )
    assert with_epochs(load_config("nn"), 10_000).network.drop_epoch == 2000  # never later than the preset's step


def test_preset_files_and_errors(tmp_path: Path, hand: RobotHand, calibration: Calibration) -> None:
    path = tmp_path / "quick.yaml"
    path.write_text("method: nn\nnetwork: {epochs: 300, lr: 2.0e-3}\n")
    assert load_config(path) == NNConfig(network=NNTraining(epochs=300, lr=2e-3))
    with pytest.raises(ConfigError, match="unknown field `epochs`"):
        convert_config({"method": "nn", "epochs": 300})  # the training settings live under "network"
    with pytest.raises(ConfigError, match="unknown field `epoch` - at network"):
        convert_config({"method": "nn", "network": {"epoch": 300}})
    with pytest.raises(ConfigError, match="Expected `int`, got `float` - at network.epochs"):
        convert_config({"method": "nn", "network": {"epochs": 1.5}})
    with pytest.raises(ConfigError, match="Expected `float` > 0.0 - at network.lr"):
        convert_config({"method": "resnn", "network": {"lr": 0.0}})
    with pytest.raises(ConfigError, match="for method 'hkvm', not 'nn'"):
        load_config("hkvm", expect=NNConfig)
    # a struct made in code is checked where it is used, before anything is trained
    bad = NNConfig(network=NNTraining(epochs=0))
    with pytest.raises(ConfigError, match="at network.epochs"):
        validated(bad)
    with pytest.raises(ConfigError, match="at network.epochs"):
        build_retargeter(bad, hand, calibration=calibration)


# ----------------------------------------------------------------------------------------- training
def test_training_reaches_a_low_loss(
    nn: LearnedRetargeter, resnn: ResidualRetargeter, datasets: dict[str, FingerDataset], hand: RobotHand
) -> None:
    for retargeter in (nn, resnn):
        assert set(retargeter.training) == set(hand.fingers)
        for finger, training in retargeter.training.items():
            assert -1.0 - 1e-6 <= training.final_loss < -0.998, (retargeter.name, finger, training)
            assert training.epochs == EPOCHS
            assert training.n_poses == len(datasets[finger].pose_ids)
            assert training.seed == finger_seed(QUICK.network.seed, finger)
    # starting from the base, Res-NN ends closer to its labels than the direct network
    assert max(t.final_loss for t in resnn.training.values()) < min(t.final_loss for t in nn.training.values())


def test_the_reported_loss_is_the_exported_networks_loss(
    nn: LearnedRetargeter, resnn: ResidualRetargeter, datasets: dict[str, FingerDataset]
) -> None:
    # minus the mean cosine similarity between prediction rows and label rows, recomputed in numpy
    # from the float32 weights the retargeters run with: the export is the trained network
    for retargeter, model in ((nn, nn.model), (resnn, resnn.residual)):
        assert isinstance(model, NNResidual)
        for finger, data in datasets.items():
            m = len(data.pose_ids)
            rows = model.networks[finger](network_inputs(data.inputs_rad)).reshape(m, -1, 2)
            if retargeter is resnn:
                rows = rows + data.base_targets.reshape(m, -1, 2)
            labels = data.label_targets.reshape(m, -1, 2)
            cosine = np.sum(rows * labels, axis=-1) / np.linalg.norm(rows, axis=-1)  # labels are unit rows
            assert -cosine.mean() == pytest.approx(retargeter.training[finger].final_loss, abs=1e-5), (retargeter.name, finger)


def test_nn_reproduces_its_training_labels(nn: LearnedRetargeter, calibration: Calibration, hand: RobotHand) -> None:
    untrained = build_retargeter(with_epochs(load_config("nn"), 1), hand, calibration=calibration)
    errors, untrained_errors = [], []
    for k, sample in enumerate(calibration.samples):
        frame = HandFrame(0.01 * k, sample.glove_angles_rad)
        q, q_untrained = nn.retarget(frame).q, untrained.retarget(frame).q
        for finger in sample.active_fingers:
            joints = hand.fingers[finger]
            errors.append(wrapped(q[joints] - sample.robot_q_rad[joints]).max())
            untrained_errors.append(wrapped(q_untrained[joints] - sample.robot_q_rad[joints]).max())
    assert max(errors) < NN_LABEL_TOL_RAD and np.median(errors) < 0.1
    assert np.median(untrained_errors) > 1.0  # what the training achieved


def test_resnn_composes_its_residual_on_the_base_and_reproduces_the_labels(
    resnn: ResidualRetargeter, calibration: Calibration, hand: RobotHand
) -> None:
    assert resnn.name == "resnn" and isinstance(resnn.base, HKVMRetargeter)
    assert resnn.base.config == QUICK_RES.base
    errors = []
    for sample, q_base in zip(calibration.samples, calibration.base_q_rad, strict=True):
        q = resnn.compose(q_base, sample.glove_angles_rad)
        rows = resnn.residual.predict(sample.glove_angles_rad)
        # every finger of the Allegro has a network; the rows follow the hand's finger order
        expected = np.arctan2(np.sin(q_base) + rows[:, 1], np.cos(q_base) + rows[:, 0])
        np.testing.assert_allclose(q, expected, rtol=0, atol=1e-15)
        for finger in sample.active_fingers:
            joints = hand.fingers[finger]
            errors.append(wrapped(q[joints] - sample.robot_q_rad[joints]).max())
    assert max(errors) < RESNN_LABEL_TOL_RAD and np.median(errors) < 0.01


def test_training_is_deterministic_and_leaves_torch_as_it_was(datasets: dict[str, FingerDataset], thumb_training: tuple) -> None:
    data = datasets["thumb"]
    threads = torch.get_num_threads()
    rng_state = torch.random.get_rng_state()
    torch.set_num_threads(2)
    try:
        state, loss, _ = train_finger_network(data.inputs_rad, data.label_targets, None, QUICK.network, seed=7)
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(threads)
    assert torch.equal(torch.random.get_rng_state(), rng_state)
    first, first_loss, _ = thumb_training
    assert list(state) == list(first)
    for key in state:
        assert torch.equal(state[key], first[key]), key
    assert loss == first_loss
    other, _, _ = train_finger_network(data.inputs_rad, data.label_targets, None, network(QUICK, epochs=1), seed=8)
    assert not torch.equal(other["0.weight"], first["0.weight"])
    assert len({finger_seed(0, "thumb"), finger_seed(0, "index"), finger_seed(1, "index")}) == 3


def test_numpy_forward_equals_torch(thumb_training: tuple, rng: np.random.Generator) -> None:
    state = thumb_training[0]
    widths = [8, 256, 256, 256, 256, 8]
    layers: list = []
    for n_in, n_out in itertools.pairwise(widths):
        layers += [torch.nn.Linear(n_in, n_out), torch.nn.ReLU()]
    torch_network = torch.nn.Sequential(*layers[:-1])  # no ReLU after the output layer
    torch_network.load_state_dict(state)
    x = network_inputs(rng.uniform(-np.pi, np.pi, size=(64, 4)))
    with torch.no_grad():
        expected = torch_network(torch.tensor(x, dtype=torch.float32)).numpy()
    numpy_network = FingerNetwork.from_state(state)
    assert [w.shape for w in numpy_network.weights] == [(8, 256), (256, 256), (256, 256), (256, 256), (256, 8)]
    assert numpy_network.n_outputs == 8
    np.testing.assert_allclose(numpy_network(x), expected, atol=1e-5, rtol=0)
    np.testing.assert_allclose(numpy_network(x[0]), expected[0], atol=1e-5, rtol=0)


def test_network_inputs_are_the_flattened_v_rows() -> None:
    angles = np.array([0.0, np.pi / 2, -np.pi / 3, 1.0])
    expected = [1.0, 0.0, 0.0, 1.0, 0.5, -np.sqrt(3) / 2, np.cos(1.0), np.sin(1.0)]
    np.testing.assert_allclose(network_inputs(angles), expected, atol=1e-15)
    assert network_inputs(np.zeros((3, 5, 4))).shape == (3, 5, 8)


def test_the_residual_network_learns_on_top_of_the_base(datasets: dict[str, FingerDataset]) -> None:
    data = datasets["index"]
    one_step = network(QUICK, epochs=1)
    _, direct_loss, _ = train_finger_network(data.inputs_rad, data.label_targets, None, one_step, seed=3)
    _, residual_loss, _ = train_finger_network(data.inputs_rad, data.label_targets, data.base_targets, one_step, seed=3)
    # after one step the direct net is still near random, the residual net is near the base (already close)
    assert residual_loss < direct_loss
    assert residual_loss < -0.9


def test_train_residual_checks_its_data() -> None:
    with pytest.raises(InvalidInputError, match=r"\(m, d\) inputs and \(m, 2\|f\|\) targets"):
        train_residual({"index": (np.zeros((3, 4)), np.zeros((3, 7)), None)}, network(QUICK, epochs=1))
    with pytest.raises(InvalidInputError, match="base rows must have the targets' shape"):
        train_residual({"index": (np.zeros((3, 4)), np.ones((3, 8)), np.ones((3, 6)))}, network(QUICK, epochs=1))


def test_fingers_trained_together_train_as_alone(datasets: dict[str, FingerDataset]) -> None:
    # Batched training (one graph for all fingers, padded to the largest pose count) must give each
    # finger the network it would get alone: same seeded start, same AdamW steps (up to float rounding).
    config = network(QUICK, epochs=200, drop_epoch=120)
    jobs = []
    for finger, residual in (("thumb", False), ("index", False), ("ring", True)):
        data = datasets[finger]
        jobs.append((data.inputs_rad, data.label_targets, data.base_targets if residual else None, 11 + len(jobs)))
    assert len({len(job[0]) for job in jobs}) == 3  # different pose counts: the padding is exercised
    together = train_finger_networks(jobs, config)
    for job, (state, loss, _) in zip(jobs, together, strict=True):
        alone, alone_loss, _ = train_finger_network(job[0], job[1], job[2], config, seed=job[3])
        assert list(state) == list(alone)
        assert loss == pytest.approx(alone_loss, abs=1e-5)
        for key in state:
            np.testing.assert_allclose(state[key].numpy(), alone[key].numpy(), atol=2e-4)


# ---------------------------------------------------------------------------------------- the model
def test_save_and_load_give_identical_predictions(nn: LearnedRetargeter, hand: RobotHand, tmp_path: Path) -> None:
    model = nn.model
    assert isinstance(model, NNResidual)
    path = tmp_path / "nn.npz"
    model.save(path)
    assert [p.name for p in tmp_path.iterdir()] == ["nn.npz"]  # written atomically
    loaded = NNResidual.load(path)
    assert loaded.fingers == model.fingers and loaded.rows_per_finger == model.rows_per_finger == (4, 4, 4, 4)
    for finger in model.fingers:
        ours, theirs = loaded.networks[finger], model.networks[finger]
        for a, b in zip(ours.weights + ours.biases, theirs.weights + theirs.biases, strict=True):
            assert a.dtype == np.float32
            np.testing.assert_array_equal(a, b)
    angles = np.random.default_rng(5).uniform(HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1], size=(16, N_GLOVE_ANGLES))
    single = np.stack([model.predict(a) for a in angles])
    np.testing.assert_array_equal(np.stack([loaded.predict(a) for a in angles]), single)
    np.testing.assert_allclose(model.predict_batch(angles), single, rtol=0, atol=1e-6)  # one matmul per layer for all
    again = LearnedRetargeter(hand, loaded)
    for k, a in enumerate(angles):
        np.testing.assert_array_equal(again.retarget(HandFrame(0.01 * k, a)).q, nn.retarget(HandFrame(0.01 * k, a)).q)


def test_the_model_runs_without_torch(nn: LearnedRetargeter, tmp_path: Path) -> None:
    # torch stays out of the per-frame path: a saved model loads and predicts in a process without it
    path, out = tmp_path / "nn.npz", tmp_path / "rows.npy"
    nn.model.save(path)
    angles = np.random.default_rng(6).uniform(HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1], size=N_GLOVE_ANGLES)
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "import numpy as np\n"
        "from respilot.residual.nn import NNResidual\n"
        f"np.save({str(out)!r}, NNResidual.load({str(path)!r}).predict(np.array({angles.tolist()!r})))\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    np.testing.assert_array_equal(np.load(out), nn.model.predict(angles))


def test_models_refuse_what_they_cannot_read(hand: RobotHand, nn: LearnedRetargeter) -> None:
    layer = [np.zeros((8, 6), dtype=np.float32)], [np.zeros(6, dtype=np.float32)]
    three_joints = FingerNetwork(*layer)
    with pytest.raises(InvalidInputError, match="one bias per weight matrix"):
        FingerNetwork(layer[0], [])
    with pytest.raises(InvalidInputError, match=r"a nn model's outputs must be pairs of V-row entries, got \{'index': 7\}"):
        NNResidual({"index": FingerNetwork([np.zeros((8, 7))], [np.zeros(7)])})
    with pytest.raises(InvalidInputError, match=r"robot fingers \['palm'\] have no glove digit"):
        NNResidual({"palm": three_joints})
    with pytest.raises(ConfigError, match="predicts 3 joints for index, hand 'allegro_right' has 4"):
        LearnedRetargeter(hand, NNResidual({"index": three_joints}))
    with pytest.raises(ConfigError, match="predicts 3 joints for index"):
        ResidualRetargeter(HKVMRetargeter(hand), NNResidual({"index": three_joints}))
    with pytest.raises(ConfigError, match=r"fingers \['pinky'\] that hand 'allegro_right' lacks"):
        ResidualRetargeter(HKVMRetargeter(hand), NNResidual({"pinky": nn.model.networks["index"]}))


def test_a_partial_residual_leaves_the_other_fingers_to_the_base(hand: RobotHand, nn: LearnedRetargeter) -> None:
    partial = NNResidual({"index": nn.model.networks["index"]})
    retargeter = ResidualRetargeter(HKVMRetargeter(hand), partial)
    q_base = np.linspace(-0.2, 0.9, hand.n_joints)
    angles = np.random.default_rng(2).uniform(HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1], size=N_GLOVE_ANGLES)
    q = retargeter.compose(q_base, angles)
    index = hand.fingers["index"]
    others = np.setdiff1d(np.arange(hand.n_joints), np.arange(hand.n_joints)[index])
    np.testing.assert_array_equal(q[others], q_base[others])
    rows = partial.predict(angles)
    np.testing.assert_allclose(q[index], angles_from_rows(np.stack([np.cos(q_base[index]), np.sin(q_base[index])], -1) + rows))


# ---------------------------------------------------------------------------------------- retarget
def test_outputs_are_finite_and_within_limits(
    nn: LearnedRetargeter, resnn: ResidualRetargeter, hand: RobotHand, rng: np.random.Generator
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
            assert result.status is not Status.HELD, (retargeter.name, i, result.message)
        retargeter.reset()


@pytest.mark.parametrize("method", ["nn", "resnn"])
def test_a_non_finite_network_holds_the_previous_output(hand: RobotHand, calibration: Calibration, method: str) -> None:
    retargeter = build_retargeter(with_epochs(load_config(method), 1), hand, calibration=calibration)
    model = retargeter.model if isinstance(retargeter, LearnedRetargeter) else retargeter.residual
    sample = calibration.samples[0]
    first = retargeter.retarget(sample.frame(timestamp_s=0.0))
    assert first.status is not Status.HELD
    model.networks["index"].biases[-1][:] = np.nan
    held = retargeter.retarget(sample.frame(timestamp_s=0.01))
    assert held.status is Status.HELD and "non-finite" in held.message
    np.testing.assert_array_equal(held.q, first.q)


def test_res_nn_on_another_base_labels_the_poses_with_that_base(hand: RobotHand, calibration: Calibration) -> None:
    # the calibration's base configurations were found by the default HKVM ("reached"); Res-NN settings
    # with another base get their own labels (a residual only applies to the base it was fitted against)
    quick = with_epochs(load_config("resnn"), 1)
    config = msgspec.structs.replace(quick, base=msgspec.structs.replace(quick.base, gamma=0.01), labels="cold")
    retargeter = build_retargeter(config, hand, calibration=calibration)
    assert isinstance(retargeter, ResidualRetargeter) and retargeter.anchoring is not None
    assert retargeter.base.config == config.base
    expected = base_labels(calibration.samples, HKVMRetargeter(hand, config.base), "cold").q_rad
    assert np.abs(expected - calibration.base_q_rad).max() > 0.05  # really other labels
    np.testing.assert_array_equal(retargeter.anchoring.anchors.base_q_rad, expected)
    same = build_retargeter(with_epochs(load_config("resnn"), 1), hand, calibration=calibration)
    np.testing.assert_array_equal(same.anchoring.anchors.base_q_rad, calibration.base_q_rad)
    no_anchors = build_retargeter(msgspec.structs.replace(config, anchors=None), hand, calibration=calibration)
    assert no_anchors.anchoring is None


def test_without_torch_training_says_what_to_install(
    monkeypatch: pytest.MonkeyPatch, hand: RobotHand, calibration: Calibration
) -> None:
    monkeypatch.setitem(sys.modules, "torch", None)
    with pytest.raises(ConfigError, match=r"pip install 'respilot\[learning\]'"):
        train_finger_network(np.zeros((3, 4)), np.ones((3, 8)), None, NNTraining(epochs=1))
    with pytest.raises(ConfigError, match=r"pip install 'respilot\[learning\]'"):
        build_retargeter(with_epochs(load_config("nn"), 1), hand, calibration=calibration)
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "import respilot.residual.nn_training as t\n"
        "from respilot.config import NNTraining, load_config\n"
        "assert load_config('nn').network.epochs == 5000\n"
        "try:\n"
        "    t.train_finger_network([[0.0] * 4] * 3, [[1.0, 0.0] * 4] * 3, None, NNTraining(epochs=1))\n"
        "except t.ConfigError as error:\n"
        "    print(error)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == TORCH_MISSING
