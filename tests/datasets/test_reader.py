import h5py
import numpy as np
import torch.utils.data

from kpbench import datasets


def test_splits_are_whole_episodes(small_dataset):
    train = datasets.load(small_dataset, "train", kind="numpy")
    test = datasets.load(small_dataset, "test", kind="numpy")
    assert len(train) + len(test) == 240 and len(test) > 0
    train_episodes = {int(train[i]["episode"]) for i in range(len(train))}
    test_episodes = {int(test[i]["episode"]) for i in range(len(test))}
    assert not train_episodes & test_episodes
    assert sorted(test_episodes) == list(train.info()["test_episodes"])


def test_dataloader_with_two_workers_returns_the_right_frames(small_dataset):
    dataset = datasets.load(small_dataset, split="train")
    assert isinstance(dataset, torch.utils.data.Dataset)
    loader = torch.utils.data.DataLoader(dataset, batch_size=16, shuffle=False, num_workers=2)
    with h5py.File(small_dataset, "r") as file:
        rows = np.flatnonzero(file["split"][()] == 0)
        expected_frames, expected_keypoints = file["frames"][()][rows], file["keypoints_2d"][()][rows]
    frames = torch.cat([batch["frame"] for batch in loader]).numpy()
    keypoints = torch.cat([batch["keypoints_2d"] for batch in loader]).numpy()
    np.testing.assert_array_equal(frames, expected_frames)
    np.testing.assert_array_equal(keypoints, expected_keypoints)


def test_numpy_batches_match_items(small_dataset):
    frames = datasets.load(small_dataset, split="all", kind="numpy")
    batch = frames.batch(np.array([0, 7, 100]))
    np.testing.assert_array_equal(batch["frame"][1], frames[7]["frame"])
    assert batch["qpos"].shape == (3, 9) and frames.info()["frames"] == 240
