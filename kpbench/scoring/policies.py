"""Which policy files a submission may name, and reading them. A seed's ``policy`` is a path
relative to the submission that must lead, without passing through a symlink, to a regular file
of at most ``MAX_POLICY_BYTES`` inside one of ``allowed_policy_roots``: a submission cannot make
the measurer open (and rank) a file it does not ship, such as another entry's or kpbench's
reference policies, or anything else on the measuring machine."""

from __future__ import annotations

import hashlib
import os
import stat
from pathlib import Path

import kpbench
from kpbench.errors import KpbenchError

# Where the reference submissions' policies are kept: the repository's baselines/policies,
# beside the kpbench package in a checkout (the policies do not travel with an installed package).
REFERENCE_POLICIES = Path(kpbench.__file__).resolve().parent.parent / "baselines" / "policies"
MAX_POLICY_BYTES = 32 << 20  # the reference MLPs are 0.3 MB; an actor a hundred times larger still fits


class PolicyPathError(KpbenchError):
    """A policy path that leaves the allowed folders, passes through a symlink, or names no
    regular file of an acceptable size."""


def allowed_policy_roots(submission_path: str | os.PathLike, is_reference: bool) -> list[Path]:
    """The folders a submission's policies must lie in (resolved): the submission file's own
    folder and, for a kpbench reference submission, the repository's ``baselines/policies``."""
    roots = [Path(submission_path).resolve().parent]
    return [*roots, REFERENCE_POLICIES.resolve()] if is_reference else roots


def resolve_policy(submission_path: str | os.PathLike, policy: str, is_reference: bool) -> Path:
    """The file a seed's ``policy`` names, checked against ``allowed_policy_roots``; raises
    ``PolicyPathError`` naming the problem."""
    if Path(policy).is_absolute():
        raise PolicyPathError(f"{policy}: an absolute policy path; give it relative to the submission file")
    folder = Path(submission_path).resolve().parent
    lexical = Path(os.path.normpath(folder / policy))
    roots = allowed_policy_roots(submission_path, is_reference)
    if not any(lexical.is_relative_to(root) for root in roots):
        where = "the submission's folder" + (" or baselines/policies" if is_reference else "")
        raise PolicyPathError(f"{policy}: outside {where}; put the policy beside the submission")
    # the path as written must be the file's real path: no component of it may be a symlink
    if Path(os.path.realpath(folder / policy)) != lexical:
        raise PolicyPathError(f"{policy}: passes through a symlink; ship the policy file itself")
    return lexical


def read_policy(submission_path: str | os.PathLike, policy: str, is_reference: bool) -> bytes:
    """The bytes of the policy file a seed names (see ``resolve_policy``); raises
    ``PolicyPathError`` for a missing, irregular or oversized file."""
    path = resolve_policy(submission_path, policy, is_reference)
    try:
        descriptor = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except FileNotFoundError:
        raise PolicyPathError(f"{policy}: no such policy file; add it beside the submission") from None
    except OSError as error:
        raise PolicyPathError(f"{policy}: cannot be opened ({error.strerror}); ship a regular .onnx file") from None
    info = os.fstat(descriptor)
    if not stat.S_ISREG(info.st_mode):
        os.close(descriptor)
        raise PolicyPathError(f"{policy}: not a regular file; ship the .onnx file itself")
    with os.fdopen(descriptor, "rb") as handle:
        data = handle.read(MAX_POLICY_BYTES + 1) if info.st_size <= MAX_POLICY_BYTES else b""
        if info.st_size > MAX_POLICY_BYTES or len(data) > MAX_POLICY_BYTES:
            raise PolicyPathError(f"{policy}: larger than the {MAX_POLICY_BYTES:,}-byte limit for a policy")
        return data


def policy_sha256(submission_path: str | os.PathLike, policy: str, is_reference: bool) -> str | None:
    """The sha256 of the policy file a seed names, or None where it cannot be read as a policy."""
    try:
        return hashlib.sha256(read_policy(submission_path, policy, is_reference)).hexdigest()
    except PolicyPathError:
        return None
