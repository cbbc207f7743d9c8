"""What an untrusted ONNX file may hold before onnxruntime sees it, read from its protobuf bytes.

Refused: any tensor whose data lives outside the file (``data_location`` EXTERNAL or
``external_data`` entries, in the graph, its subgraphs and node attributes), since onnxruntime
would open that file on the policy's behalf; model-local functions and training information; and
operator domains other than the default ONNX set ("" / "ai.onnx"). ``ai.onnx.ml`` (tree
ensembles, label encoders, maps and sequences of strings) is refused too: a policy maps float
observations to float actions, which the default set expresses (every policy kpbench exports uses
it alone), and each further domain is more of onnxruntime that an untrusted file can reach.

The file is read with a few lines of protobuf wire-format decoding rather than the ``onnx``
package, whose import (1.2 s, most of it ml_dtypes) would be most of a sandbox worker's start.
"""

from __future__ import annotations

from collections.abc import Iterator

from kpbench.errors import KpbenchError

STANDARD_DOMAINS = ("", "ai.onnx")
MAX_NESTING = 64  # subgraphs inside subgraphs; a hostile file could nest past Python's stack

# Field numbers of onnx.proto (onnx/onnx.proto3), the few this check reads.
MODEL_GRAPH, MODEL_OPSETS, MODEL_TRAINING, MODEL_FUNCTIONS = 7, 8, 20, 25
OPSET_DOMAIN = 1
GRAPH_NODES, GRAPH_INITIALIZERS, GRAPH_SPARSE_INITIALIZERS = 1, 5, 15
NODE_ATTRIBUTES, NODE_OP_TYPE, NODE_DOMAIN = 5, 4, 7
ATTRIBUTE_TENSOR, ATTRIBUTE_GRAPH, ATTRIBUTE_TENSORS, ATTRIBUTE_GRAPHS = 5, 6, 10, 11
ATTRIBUTE_SPARSE_TENSOR, ATTRIBUTE_SPARSE_TENSORS = 22, 23
TENSOR_NAME, TENSOR_EXTERNAL_DATA, TENSOR_DATA_LOCATION = 8, 13, 14
SPARSE_VALUES, SPARSE_INDICES = 1, 2
EXTERNAL = 1  # TensorProto.DataLocation.EXTERNAL
LENGTH_DELIMITED = 2


class ModelError(KpbenchError, ValueError):
    """An ONNX file kpbench will not run: external data, a non-standard operator domain, or not ONNX."""


def _varint(data: memoryview, at: int) -> tuple[int, int]:
    value, shift = 0, 0
    while True:
        if at >= len(data) or shift > 63:
            raise ModelError("not a readable ONNX policy (a truncated or malformed protobuf varint)")
        byte = data[at]
        value |= (byte & 0x7F) << shift
        at, shift = at + 1, shift + 7
        if byte < 0x80:
            return value, at


def _fields(data: memoryview) -> Iterator[tuple[int, int, memoryview | int]]:
    """(field number, wire type, value) of each field of one protobuf message; a length-delimited
    value is its bytes, a varint its number, a fixed-size one its bytes."""
    at = 0
    while at < len(data):
        key, at = _varint(data, at)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, at = _varint(data, at)
            yield number, wire, value
            continue
        if wire == LENGTH_DELIMITED:
            size, at = _varint(data, at)
        elif wire in (1, 5):
            size = 8 if wire == 1 else 4
        else:  # groups (3, 4) are not in onnx.proto; anything else is not protobuf
            raise ModelError(f"not a readable ONNX policy (protobuf wire type {wire}, which onnx.proto never uses)")
        if at + size > len(data):
            raise ModelError("not a readable ONNX policy (a protobuf field runs past the end of the file)")
        yield number, wire, data[at : at + size]
        at += size


def _messages(data: memoryview, number: int) -> Iterator[memoryview]:
    for field, wire, value in _fields(data):
        if field == number and wire == LENGTH_DELIMITED:
            yield value


def _text(data: memoryview, number: int) -> str:
    for value in _messages(data, number):
        return bytes(value).decode("utf-8", errors="replace")
    return ""


def _check_tensor(tensor: memoryview, where: str) -> None:
    external = any(
        (field == TENSOR_EXTERNAL_DATA and wire == LENGTH_DELIMITED)
        or (field == TENSOR_DATA_LOCATION and wire == 0 and value == EXTERNAL)
        for field, wire, value in _fields(tensor)
    )
    if external:
        name = _text(tensor, TENSOR_NAME) or "unnamed"
        raise ModelError(
            f"{where} tensor {name!r} keeps its data in an external file; save the model with all its "
            "weights inside it (onnx.save without save_as_external_data)"
        )


def _check_sparse(sparse: memoryview, where: str) -> None:
    for part in (SPARSE_VALUES, SPARSE_INDICES):
        for tensor in _messages(sparse, part):
            _check_tensor(tensor, where)


def _check_domain(domain: str, what: str) -> None:
    if domain not in STANDARD_DOMAINS:
        raise ModelError(
            f"{what} uses operator domain {domain!r}; only the default ONNX operator set (domain '' or "
            "'ai.onnx') is accepted: export the policy with standard operators"
        )


def _check_graph(graph: memoryview, depth: int) -> None:
    if depth > MAX_NESTING:
        raise ModelError(f"subgraphs nested more than {MAX_NESTING} deep")
    for field, wire, value in _fields(graph):
        if wire != LENGTH_DELIMITED:
            continue
        if field == GRAPH_INITIALIZERS:
            _check_tensor(value, "initializer")
        elif field == GRAPH_SPARSE_INITIALIZERS:
            _check_sparse(value, "sparse initializer")
        elif field == GRAPH_NODES:
            _check_node(value, depth)


def _check_node(node: memoryview, depth: int) -> None:
    _check_domain(_text(node, NODE_DOMAIN), f"node {_text(node, NODE_OP_TYPE) or '?'}")
    for attribute in _messages(node, NODE_ATTRIBUTES):
        for field, wire, value in _fields(attribute):
            if wire != LENGTH_DELIMITED:
                continue
            if field in (ATTRIBUTE_TENSOR, ATTRIBUTE_TENSORS):
                _check_tensor(value, "attribute")
            elif field in (ATTRIBUTE_SPARSE_TENSOR, ATTRIBUTE_SPARSE_TENSORS):
                _check_sparse(value, "attribute")
            elif field in (ATTRIBUTE_GRAPH, ATTRIBUTE_GRAPHS):
                _check_graph(value, depth + 1)


def check_model(model: bytes) -> None:
    """Raises ``ModelError`` (one line) where the serialized ONNX ``model`` holds anything this
    module refuses; returns quietly for a self-contained model on the default operator set."""
    data = memoryview(model)
    graphs = 0
    for field, wire, value in _fields(data):
        if wire != LENGTH_DELIMITED:
            continue
        if field == MODEL_OPSETS:
            _check_domain(_text(value, OPSET_DOMAIN), "its opset_import")
        elif field == MODEL_FUNCTIONS:
            raise ModelError("model-local functions are refused; export the policy without them")
        elif field == MODEL_TRAINING:
            raise ModelError("training information is refused; export the inference graph alone")
        elif field == MODEL_GRAPH:
            graphs += 1
            _check_graph(value, 0)
    if not graphs:
        raise ModelError("not a readable ONNX policy (no graph in it)")


TENSOR_DOC_STRING = 12
NETWORK_FIELDS = 200_000  # initializers, nodes and their parts read at most (kpbench's policies: under 1,000)
NODE_NAME, NODE_DOC_STRING = 3, 6


def network(model: bytes) -> str:
    """A sha256 of what a policy computes with, blind to what it is called: its initializers'
    contents (shape, type and data, as a multiset: their names and order left out) and its nodes'
    operators and attributes in order (node names and doc strings left out). Two files that differ
    only in metadata, doc strings, producer or tensor names have one ``network``: one trained
    policy shipped as several "seeds", or someone else's policy with a new doc string. A
    deterrent, not a proof: one weight changed by a rounding step, or an extra Identity node,
    makes another network that acts the same. Raises ``ModelError`` where the bytes are not ONNX
    or hold more than ``NETWORK_FIELDS`` entries (a file made to be slow to read)."""
    import hashlib

    # every graph field, in order: protobuf merges repeated ones into the graph onnxruntime runs
    graphs = [value for field, wire, value in _fields(memoryview(model)) if field == MODEL_GRAPH and wire == 2]
    if not graphs:
        raise ModelError("not a readable ONNX policy (no graph in it)")
    tensors, nodes, budget = [], hashlib.sha256(), NETWORK_FIELDS
    for field, wire, value in (item for graph in graphs for item in _fields(graph)):
        budget -= 1
        if budget < 0:
            raise ModelError(f"more than {NETWORK_FIELDS:,} graph entries; no policy kpbench runs has as many")
        if wire != LENGTH_DELIMITED:
            continue
        if field == GRAPH_INITIALIZERS:
            kept = hashlib.sha256()
            for part, part_wire, content in _fields(value):
                budget -= 1
                if part not in (TENSOR_NAME, TENSOR_DOC_STRING):
                    kept.update(f"{part}:{part_wire}:".encode())
                    kept.update(bytes(content) if isinstance(content, memoryview) else str(content).encode())
            tensors.append(kept.hexdigest())
        elif field == GRAPH_NODES:
            for part, _, content in _fields(value):
                budget -= 1
                if part in (NODE_OP_TYPE, NODE_DOMAIN, NODE_ATTRIBUTES):
                    nodes.update(f"{part}:".encode())
                    nodes.update(bytes(content) if isinstance(content, memoryview) else str(content).encode())
            nodes.update(b";")
    return hashlib.sha256(("".join(sorted(tensors)) + nodes.hexdigest()).encode()).hexdigest()
