import numpy as np

from kpbench import media


def test_overlay_colours_each_keypoint_by_index():
    frame = np.zeros((128, 128, 3), np.uint8)
    keypoints = np.array([[10.0, 20.0], [100.0, 90.0], [np.nan, 5.0]])
    image = media.overlay_keypoints(frame, keypoints, scale=4)
    assert image.shape == (512, 512, 3)
    for k, (x, y) in enumerate(keypoints[:2]):
        centre = image[int(y * 4 + 1.5), int(x * 4 + 1.5)]
        np.testing.assert_array_equal(centre, media.PALETTE[k])
    assert image.sum() > 0


def test_grid_tiles_row_by_row():
    tiles = [np.full((4, 6, 3), i, np.uint8) for i in range(5)]
    canvas = media.grid(tiles, columns=3)
    assert canvas.shape == (8, 18, 3)
    assert canvas[5, 2, 0] == 3 and canvas[5, 14, 0] == 0  # last row padded with black
