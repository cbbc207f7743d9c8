"""A real HTTP server on 127.0.0.1, a private cache for every test, a way to damage a frame, and
small synthetic files whose columns can be crafted."""

from __future__ import annotations

import http.server
import threading
import time
import zlib
from pathlib import Path

import h5py
import numpy as np
import pytest

from kpbench import datasets
from kpbench.datasets import download, schema


def _corrupt_frame(path: Path, row: int) -> None:
    """Flips a byte inside frame ``row``'s compressed chunk, one that changes what it inflates
    to (some bits of a deflate stream, such as unused code lengths, change nothing)."""
    with h5py.File(path, "r") as file:
        info = file["frames"].id.get_chunk_info_by_coord((row, *(0,) * (file["frames"].ndim - 1)))
    with open(path, "r+b") as handle:
        handle.seek(info.byte_offset)
        chunk = bytearray(handle.read(info.size))
        original = zlib.decompress(bytes(chunk))
        for position in range(info.size // 2, info.size):
            chunk[position] ^= 0xFF
            try:
                if zlib.decompress(bytes(chunk)) != original:
                    break
            except zlib.error:
                break
            chunk[position] ^= 0xFF
        handle.seek(info.byte_offset + position)
        handle.write(bytes([chunk[position]]))


@pytest.fixture
def corrupt_frame():
    """``corrupt_frame(path, row)`` damages frame ``row`` of the file at ``path``."""
    return _corrupt_frame


class _Handler(http.server.BaseHTTPRequestHandler):
    """Serves the server's files with Range support; paths under /cut/ stop half-way once, under
    /slow/ trickle a byte every 20 ms for 2 s and stop (once), under /paced/ come 16 kB every
    5 ms, under /long/ go on past the file with up to 64 MB of other bytes and no Content-Length."""

    def log_message(self, *args) -> None:  # keep test output quiet
        pass

    def do_GET(self) -> None:
        server = self.server
        server.requests.append((self.path, self.headers.get("Range")))
        mode, _, name = self.path.lstrip("/").rpartition("/")
        path = server.root / name
        if not path.is_file():
            self.send_error(404, "Not Found")
            return
        data = path.read_bytes()
        start = 0
        if self.headers.get("Range"):
            start = int(self.headers["Range"].removeprefix("bytes=").split("-")[0])
            if start >= len(data):
                self.send_error(416, "Range Not Satisfiable")
                return
            self.send_response(206)
            self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
        else:
            self.send_response(200)
        body = data[start:]
        if mode != "long":
            self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        try:
            if mode == "cut" and not server.cut_done:
                server.cut_done = True
                self.wfile.write(body[: len(body) // 2])
                self.wfile.flush()
                self.connection.shutdown(2)  # the transfer dies mid-file
            elif mode == "paced":
                for start in range(0, len(body), 1 << 14):
                    self.wfile.write(body[start : start + (1 << 14)])
                    self.wfile.flush()
                    time.sleep(0.005)
            elif mode == "slow" and not server.slow_done:
                server.slow_done = True
                for byte in body[:100]:
                    self.wfile.write(bytes([byte]))
                    self.wfile.flush()
                    time.sleep(0.02)
                self.connection.shutdown(2)
            else:
                self.wfile.write(body)
                for _ in range(64 if mode == "long" else 0):
                    self.wfile.write(bytes(1 << 20))
                    server.sent_past_the_end += 1 << 20
        except (BrokenPipeError, ConnectionResetError):
            pass  # the client stopped reading


@pytest.fixture
def http_server(tmp_path):
    root = tmp_path / "served"
    root.mkdir()
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    server.root, server.requests, server.cut_done, server.slow_done = root, [], False, False
    server.sent_past_the_end = 0
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    server.url = f"http://127.0.0.1:{server.server_address[1]}"
    yield server
    server.shutdown()
    server.server_close()


@pytest.fixture(autouse=True)
def isolated_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("KPBENCH_HOME", str(tmp_path / "home"))
    monkeypatch.delenv("KPBENCH_DATA_URL", raising=False)
    monkeypatch.setattr(download, "BACKOFF_SECONDS", 0.01)


POLICY = "policy:baselines/policies/walker-joints-v0-seed0.onnx@0.1"
ACTIONS = datasets.Plan("walker-joints", 84, ("random", POLICY), seed=5, episode_steps=21)


@pytest.fixture(scope="session")
def action_dataset(tmp_path_factory):
    """84 frames of walker-joints in 4 episodes of 20 steps: random actions and a reference policy."""
    return datasets.collect(ACTIONS, tmp_path_factory.mktemp("episodes") / "actions.h5", progress=False)


@pytest.fixture(scope="module")
def episodes(action_dataset):
    """``action_dataset``'s episodes with all four observations."""
    loaded = datasets.load(action_dataset, split="all", kind="episodes")
    yield loaded
    loaded.close()


def write_synthetic(path: Path, dims: schema.Dims, frames: int = 6, **replace: np.ndarray) -> dict[str, np.ndarray]:
    """A complete file of sizes ``dims`` whose columns mean what they say: two episodes of
    steps 0, 1, ..., the second one the test split, from source 0 (``random``), with texture
    ``train-001``; random states and frames. ``replace`` substitutes columns before the state
    digest is computed, so that a crafted file passes every byte-level check. Returns what the
    file holds."""
    rng = np.random.default_rng(0)
    arrays = {
        name: rng.integers(0, 250, (frames, *field.row_shape(dims))).astype(field.dtype)
        for name, field in schema.FIELDS.items()
    }
    half = frames // 2
    arrays.update(
        episode=(np.arange(frames) >= half).astype(np.int32),
        step=np.r_[np.arange(half), np.arange(frames - half)].astype(np.int32),
        split=(np.arange(frames) >= half).astype(np.uint8),
        source=np.zeros(frames, np.uint8),
        texture=np.full(frames, b"train-001", "S16"),
    )
    arrays.update({name: np.asarray(value, schema.FIELDS[name].dtype) for name, value in replace.items()})
    attributes = {name: "x" for name in schema.ATTRIBUTES}
    attributes.update({name: {} for name in schema.JSON_ATTRIBUTES})
    attributes.update(
        schema_version=schema.SCHEMA_VERSION,
        domain="walker",
        background="black",
        frames=frames,
        episodes=2,
        sources=["random"],
        keypoint_names=[f"point{i}" for i in range(dims.keypoints)],
        test_episodes=np.array([1]),
        plan={"task_id": "x", "frames": frames, "sources": ["random"], "seed": 0, "episode_steps": 3, "shards": 1},
        state_sha256=schema.state_digest(arrays),
    )
    with schema.create(path, frames, dims) as file:
        for name, array in arrays.items():
            file[name][...] = array
        schema.write_attributes(file, attributes)
    return arrays
