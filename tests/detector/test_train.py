import dataclasses
import json
import math

import numpy as np
import pytest
import torch

from kpbench import software
from kpbench.detector.config import DetectorConfig, TrainConfig
from kpbench.detector.train import learning_rate, train
from kpbench.observations import weights


def test_learning_rate_schedules():
    assert learning_rate(1e-3, "constant", 500, 1000) == 1e-3
    assert math.isclose(learning_rate(1e-3, "cosine", 0, 1000), 1e-3)
    assert math.isclose(learning_rate(1e-3, "cosine", 999, 1000), 1e-4)
    middle = learning_rate(1e-3, "cosine", 500, 1000)
    assert 1e-4 < middle < 1e-3 and math.isclose(middle, 5.5e-4, rel_tol=0.01)
    with pytest.raises(ValueError, match="lr schedule 'linear' is not one of"):
        learning_rate(1e-3, "linear", 0, 10)


def test_a_short_run_lowers_the_loss_resumes_and_writes_a_card(small_dataset, tmp_path):
    out = tmp_path / "run"
    run = TrainConfig(str(small_dataset), str(out), keypoints=6, conditional=True, batch_size=8, lr=1e-3)
    before = train(dataclasses.replace(run, steps=1, eval_every=1), progress=False)
    first_loss = before["quality"]["heldout_reconstruction_loss"]
    priors = {"separation": 0.01, "concentration": 0.01}
    after = train(dataclasses.replace(run, steps=60, eval_every=60, **priors), progress=False)
    assert after["training"]["separation"] == 0.01 and after["training"]["concentration"] == 0.01
    assert after["quality"]["heldout_reconstruction_loss"] < first_loss
    card = json.loads((out / weights.CONFIG).read_text())
    assert card["dataset"]["name"] == "small" and len(card["dataset"]["sha256"]) == 64
    assert card["dataset"]["path"] == "small.h5"  # outside the working folder: the name alone
    assert card["software"] == software.versions()
    assert set(card["quality"]["error_pct_of_width"]) == {"detector", "mean_pose", "random_init", "pca20"}
    assert weights.load_checkpoint(out / "checkpoint.pt")["step"] == 60  # resumed from step 1
    assert (out / "overlays.png").exists() and (out / "reconstructions.png").exists()
    assert any((out / "tensorboard").iterdir())
    detector, _ = weights.load(out)
    assert detector.config == DetectorConfig(keypoints=6, conditional=True)


def test_rotate_moves_a_point_where_its_matrix_says():
    import torch

    from kpbench.detector.train import rotate

    image = torch.zeros(1, 3, 65, 65)
    image[0, :, 16, 48] = 1.0  # row 16, column 48: (x, y) = (0.5, -0.5) in [-1, 1] units
    rotated, moves = rotate(image, torch.tensor([math.pi / 2]))
    row, column = divmod(int(rotated[0, 0].argmax()), 65)
    found = torch.tensor([column / 32 - 1, row / 32 - 1])
    expected = moves[0] @ torch.tensor([0.5, -0.5])
    torch.testing.assert_close(found, expected, atol=1e-5, rtol=0)
    assert not torch.allclose(expected, torch.tensor([0.5, -0.5]))


def test_spread_is_zero_for_a_one_cell_heatmap_and_grows_with_width():
    import torch

    from kpbench.detector.train import spread
    from kpbench.observations.network import spatial_softmax

    sharp = torch.full((1, 2, 16, 16), -1e4)
    sharp[0, 0, 3, 12] = 0.0
    sharp[0, 1] = 0.0  # uniform
    keypoints, _, probabilities = spatial_softmax(sharp)
    variance = spread(probabilities, keypoints)[0]
    assert abs(float(variance[0])) < 1e-5
    grid = torch.linspace(-1, 1, 16)
    uniform = 2 * float(((grid - grid.mean()) ** 2).mean())  # variance of x plus that of y
    assert math.isclose(float(variance[1]), uniform, rel_tol=1e-4)


def test_overlap_is_one_for_coincident_keypoints_and_vanishes_when_apart():
    import torch

    from kpbench.detector.train import overlap

    together = torch.zeros(1, 4, 2)
    apart = torch.tensor([[[-0.9, -0.9], [0.9, -0.9], [-0.9, 0.9], [0.9, 0.9]]])
    assert math.isclose(float(overlap(together, 0.12)[0]), 1.0, rel_tol=1e-6)
    assert float(overlap(apart, 0.12)[0]) < 1e-10
    two = torch.tensor([[[0.0, 0.0], [0.12, 0.0]]])  # one sigma apart: exp(-1/2)
    assert math.isclose(float(overlap(two, 0.12)[0]), math.exp(-0.5), rel_tol=1e-5)


def test_cross_background_distillation_moves_textured_keypoints_to_the_black_teacher_s(small_dataset, tmp_path):
    from kpbench.datasets import rerender
    from kpbench.datasets.reader import KeypointFrames
    from kpbench.detector import evaluate

    teacher_folder = weights.SHIPPED / "walker-black-v1"  # a fixed teacher: the weights walker-learned-kp-v1 pins
    teacher, _ = weights.load(teacher_folder)
    test = evaluate.Split.load(small_dataset, "test")
    black = rerender.on_background(KeypointFrames(small_dataset, "test").info(), test.qpos, test.qvel, progress=False)
    wanted = evaluate.detect(teacher, black)[0]

    def gap(detector) -> float:  # on held-out textured frames, against the teacher on their black renders
        return float(np.linalg.norm(evaluate.detect(detector, test.frames)[0] - wanted, axis=-1).mean())

    recipe = {"target": "black", "teacher": str(teacher_folder), "distill": 1.0, "init": str(teacher_folder)}
    run = TrainConfig(str(small_dataset), str(tmp_path / "student"), steps=40, batch_size=8, lr=1e-3, **recipe)
    card = train(run, progress=False)
    student, _ = weights.load(tmp_path / "student")
    assert gap(student) < 0.7 * gap(teacher), (gap(student), gap(teacher))
    assert student.config == teacher.config  # a fine-tuning keeps its start's config
    training = card["training"]
    assert training["privileged_signal"].startswith("the black re-render") and training["target"] == "black"
    assert training["teacher"]["sha256"] == training["init"]["sha256"] == weights.weights_sha256(teacher_folder)


@pytest.mark.slow  # two 100-step trainings beside a teacher; the default tier distils from one
def test_equivariance_with_a_teacher_teaches_the_teacher_s_keypoints_in_any_orientation(small_dataset, tmp_path):
    from kpbench.datasets import rerender
    from kpbench.datasets.reader import KeypointFrames
    from kpbench.detector import evaluate
    from kpbench.detector.train import rotate

    teacher_folder = str(weights.SHIPPED / "walker-black-v1")
    teacher, _ = weights.load(teacher_folder)
    test = evaluate.Split.load(small_dataset, "test")
    black = rerender.on_background(KeypointFrames(small_dataset, "test").info(), test.qpos, test.qvel, progress=False)
    wanted = torch.from_numpy(evaluate.detect(teacher, black)[0])

    def turned_gap(detector) -> float:  # textured frames turned a quarter, a half, three quarters round
        gaps = []
        for angle in (math.pi / 2, math.pi, -math.pi / 2):
            with torch.no_grad():
                turned, moves = rotate(
                    detector.prepare(torch.from_numpy(test.frames)), torch.full((len(wanted),), angle)
                )
                found, _ = detector(turned)
            gaps.append(float(torch.linalg.norm(found - torch.einsum("bij,bkj->bki", moves, wanted), dim=-1).mean()))
        return sum(gaps) / len(gaps)

    def student(name: str, equivariance: float):
        recipe = {"target": "black", "teacher": teacher_folder, "distill": 1.0, "init": teacher_folder}
        options = {"steps": 100, "batch_size": 8, "lr": 1e-3, "seed": 0, "equivariance": equivariance}
        train(TrainConfig(str(small_dataset), str(tmp_path / name), **recipe, **options), progress=False)
        return weights.load(tmp_path / name)[0]

    upright, turned = student("upright", 0.0), student("turned", 1.0)
    assert turned_gap(turned) < 0.8 * turned_gap(upright), (turned_gap(turned), turned_gap(upright))
