"""Walks saved by the run that walked them, found again by what defines them.

A walk of :func:`pmirl.navigation.lockstep.walk_many` is a function of its job (the scene, the
agent and its parameters, the seed, the step limit, the sampling, the step length) and of the
navigation settings. :func:`walk_key` digests all of these *but the seed*; :func:`save_walks`
writes walks with their keys (``.npz``, from :func:`keyed_walks`) and :func:`load_walks` reads
them back as ``{key: positions [T, 2]}``. Another command that would walk the same agent
through the same scene can then show the stored walk instead of walking again: the study page
(:mod:`pmirl.browser.walks`) shows Figure 4.5's walks so (``figure-4.5-walks.npz``).

Without the seed in the key, a softmax walk found so is *a* walk of that agent there (the
first one stored), not the one the reader's own seed would have drawn; a greedy walk has no
randomness, so it is the same walk. Only agents whose parameters the key can name are stored
(:func:`agent_signature`: the modular agent and Reflex); the others (the random walker) are
not.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pmirl.fitting.result import model_to_dict
from pmirl.navigation.agents import ModularAgent, ReflexAgent
from pmirl.navigation.decisions import NavigationConfig
from pmirl.navigation.lockstep import WalkJob

FORMAT = "pmirl-walks-1"
"""The ``format`` entry of a walks file (another one is refused)."""


def agent_signature(agent) -> bytes | None:
    """What an agent walks by: the modular agent's model and parameter vector, Reflex's
    settings; None for any other agent (it is not stored)."""
    if isinstance(agent, ModularAgent):
        model = json.dumps(model_to_dict(agent.model), sort_keys=True, default=str)
        return b"modular" + model.encode() + np.ascontiguousarray(agent.theta, float).tobytes()
    if type(agent) is ReflexAgent:
        return b"reflex" + repr(sorted(vars(agent).items())).encode()
    return None


def walk_key(job: WalkJob, config: NavigationConfig) -> str | None:
    """The digest (hex) of everything ``job``'s walk is made of but its seed; None when the
    agent has no :func:`agent_signature` or the job has environment options."""
    agent = agent_signature(job.agent)
    if agent is None or job.env_options:
        return None
    scene = job.scene
    digest = hashlib.blake2b(digest_size=16)
    digest.update(agent)
    for points in (scene.targets, scene.obstacles, scene.path, scene.start):
        value = np.ascontiguousarray(points, dtype=np.float64)
        digest.update(f"{value.shape}".encode() + value.tobytes())
    settings = (
        scene.start_heading_deg,
        scene.room,
        scene.target_radius,
        scene.obstacle_radius,
        job.max_steps,
        job.sampling,
        float(job.step_length).hex(),
        repr(config),
    )
    digest.update(repr(settings).encode())
    return digest.hexdigest()


def keyed_walks(
    jobs: Sequence[WalkJob], walks: Sequence, config: NavigationConfig
) -> dict[str, np.ndarray]:
    """``{key: positions [T, 2]}`` of ``walks`` (the walked trials of ``jobs``, in order) under
    their :func:`walk_key`: the first walk of a key, none of the walks without a key."""
    if len(jobs) != len(walks):
        raise ValueError(f"{len(jobs)} jobs for {len(walks)} walks")
    out: dict[str, np.ndarray] = {}
    for job, walk in zip(jobs, walks, strict=True):
        key = walk_key(job, config)
        if key is not None and key not in out:
            out[key] = np.asarray(walk.position, dtype=np.float64).reshape(-1, 2)
    return out


def save_walks(path: str | Path, walks: dict[str, np.ndarray]) -> Path:
    """Write ``{key: positions [T, 2]}`` (:func:`keyed_walks`) to ``path`` (``.npz``)."""
    parts = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in walks.values()]
    path = Path(path)
    with path.open("wb") as handle:
        np.savez(
            handle,
            format=np.array(FORMAT),
            keys=np.array(list(walks), dtype="U32"),
            lengths=np.array([len(p) for p in parts], dtype=np.int64),
            positions=np.concatenate(parts) if parts else np.zeros((0, 2)),
        )
    return path


def load_walks(path: str | Path) -> dict[str, np.ndarray]:
    """The walks of a :func:`save_walks` file: ``{key: positions [T, 2]}``.

    Raises:
        ValueError: the file is not a walks file of this format, or is inconsistent (the file
            is named).
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["format"]) != FORMAT:
                raise ValueError(f"format {str(data['format'])!r}, expected {FORMAT!r}")
            keys, lengths, positions = data["keys"], data["lengths"], data["positions"]
    except (OSError, KeyError, ValueError, EOFError) as error:
        raise ValueError(f"{path}: not a walks file ({error})") from error
    if lengths.shape != keys.shape or positions.shape != (int(lengths.sum()), 2):
        raise ValueError(
            f"{path}: {keys.size} keys, {lengths.size} lengths and {positions.shape[0]} "
            "positions do not match"
        )
    ends = np.cumsum(lengths)
    return {str(k): positions[end - n : end] for k, n, end in zip(keys, lengths, ends, strict=True)}
