import pytest
import torch

from kpbench.detector import silhouette
from kpbench.detector.config import Recipe
from kpbench.errors import InvalidArgumentError


def _frame_with_bar(x0: int, x1: int, y0: int, y1: int, size: int = 128) -> torch.Tensor:
    frame = torch.zeros((1, size, size, 3), dtype=torch.uint8)
    frame[0, y0:y1, x0:x1] = 200
    return frame


def test_silhouette_is_the_non_black_pixels():
    masks = silhouette.silhouettes(_frame_with_bar(0, 64, 0, 128))  # the left half of the image
    grid = masks.reshape(silhouette.GRID, silhouette.GRID)
    assert grid[:, : silhouette.GRID // 2].all() and not grid[:, silhouette.GRID // 2 :].any()
    assert silhouette.silhouettes(torch.zeros((2, 128, 128, 3), dtype=torch.uint8)).sum() == 0


def test_coverage_is_zero_when_every_body_cell_has_a_keypoint_near_it_and_grows_with_the_gap():
    masks = silhouette.silhouettes(_frame_with_bar(60, 68, 0, 128))  # a vertical limb at x = 0
    along = torch.tensor([[[0.0, y] for y in torch.linspace(-0.95, 0.95, 12)]])
    assert silhouette.coverage_loss(along, masks, radius=0.1).item() == 0
    top_only = torch.tensor([[[0.0, -0.9]] * 12])
    half = torch.tensor([[[0.0, y] for y in torch.linspace(-0.95, 0.0, 12)]])
    uncovered, partly = silhouette.coverage_loss(top_only, masks, 0.1), silhouette.coverage_loss(half, masks, 0.1)
    assert uncovered.item() > partly.item() > 0


def test_off_body_loss_pulls_a_floating_keypoint_towards_the_body():
    masks = silhouette.silhouettes(_frame_with_bar(60, 68, 0, 128))
    keypoints = torch.tensor([[[0.0, 0.0], [0.6, 0.0]]], requires_grad=True)  # one on the limb, one beside it
    loss = silhouette.off_body_loss(keypoints, masks, margin=0.04)
    assert loss.item() > 0
    loss.sum().backward()
    assert keypoints.grad[0, 0].abs().sum() == 0  # the one on the body feels nothing
    assert keypoints.grad[0, 1, 0] > 0  # descending the gradient moves the floating one left, onto the limb


def test_frames_without_a_body_add_nothing_and_keep_gradients_finite():
    masks = silhouette.silhouettes(torch.zeros((3, 128, 128, 3), dtype=torch.uint8))
    keypoints = torch.rand((3, 10, 2), requires_grad=True)
    loss = silhouette.coverage_loss(keypoints, masks, 0.08) + silhouette.off_body_loss(keypoints, masks, 0.04)
    assert (loss == 0).all()
    loss.sum().backward()
    assert torch.isfinite(keypoints.grad).all()


@pytest.mark.parametrize("field", ["coverage", "on_body", "coverage_radius"])
@pytest.mark.parametrize("value", [-1.0, float("nan"), float("inf")])
def test_recipe_refuses_negative_or_non_finite_silhouette_weights(field, value):
    with pytest.raises(InvalidArgumentError, match="finite"):
        Recipe(**{field: value})
