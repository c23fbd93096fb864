"""Checkpoints: an agent's complete learning state as bytes, and the agent rebuilt from them.

Format 1, what :func:`save_agent` writes, is a zip of plain data. Nothing in it is a pickled
object, so reading one runs no code that came with it:

- ``manifest.json``: ``{"format": "coachable-agent", "version": 1, "algorithm", "env",
  "config", "observation_space", "n_actions", "seed", "episodes"}``. ``config`` is what
  ``agents.registry.resolve_config`` made; with the observation space (``{"kind": "box", "low",
  "high", "dtype"}``, ``"discrete"`` or ``"multi_discrete"``) and the rest it is what
  ``build_agent`` needs to build the same agent again.
- ``state.json``: ``FusionAgent.state_dict()``, which gathers every part's ``state_dict()``
  (learners, weight rule, policy, credit window) and the episode in progress. In it an array is
  ``{"__array__": "arrays/3.npy"}``, a numpy scalar ``{"__scalar__": "float32", "value": 1.5}``
  and a torch state dict ``{"__torch__": "torch/0.pt"}``. It is JSON as Python writes it: NaN and
  Infinity stand for a loss not computed yet and a credit window that saw no time yet.
- ``arrays/N.npy``: numpy arrays (weights, eligibility traces, replay memories, traces xi,
  features of the current state), ``numpy.save``d and read with ``allow_pickle=False``.
- ``torch/N.pt``: the torch state dicts of networks and optimisers, ``torch.save``d and read
  with ``weights_only=True``. Random generators are saved as numpy's state dicts (plain ints).

:func:`load_agent` builds the agent from the manifest through the registry, exactly as
``make_agent`` builds one, and then hands each part its state; every part checks what it gets.
Entries are written in a fixed order with a fixed date, so the same state gives the same bytes;
members of more than 256 kB (full replay memories: random floats, which deflate barely shrinks)
are stored uncompressed, so saving stays quick.

Format 0 is what Coachable stored before format 1: a pickle of the agent, read only for data
that starts with a pickle header and only by the restricted unpickler of
:mod:`agents.legacy_checkpoint`. Anything that is not a checkpoint of a known format and version
raises ValueError saying what is wrong.
"""

from __future__ import annotations

import io
import json
import zipfile
from typing import Any

import numpy as np
import torch
from gymnasium import spaces

from agents.agent import FusionAgent
from agents.legacy_checkpoint import is_pickle, load_format_0

FORMAT = "coachable-agent"
VERSION = 1
_DATE = (1980, 1, 1, 0, 0, 0)
"""The date of every zip entry: the same state gives the same bytes."""
_TAGS = ("__array__", "__scalar__", "__torch__")
_STORED = 256 * 1024
"""Members larger than this many bytes are stored, not deflated."""


# -- format 1 ---------------------------------------------------------------------------------


def save_agent(agent: FusionAgent) -> bytes:
    """``agent``'s complete learning state as a format 1 checkpoint."""
    blueprint = agent.blueprint
    if blueprint is None:
        raise ValueError(
            f"{agent.name}: an agent assembled by hand cannot be saved; "
            "build it with agents.registry.make_agent"
        )
    writer = _Writer()
    state = writer.encode(agent.state_dict(), "state")
    manifest = {
        "format": FORMAT,
        "version": VERSION,
        "algorithm": agent.name,
        "env": blueprint.config["env"],
        "config": blueprint.config,
        "observation_space": space_to_data(blueprint.observation_space),
        "n_actions": blueprint.n_actions,
        "seed": blueprint.seed,
        "episodes": blueprint.episodes,
    }
    files = {"manifest.json": _json(manifest), "state.json": _json(state), **writer.files}
    return _zip(files)


def load_agent(data: bytes) -> FusionAgent:
    """The agent a checkpoint of format 1 (or a format 0 pickle) holds, ready to go on learning."""
    if not isinstance(data, bytes | bytearray | memoryview):
        raise TypeError(f"a checkpoint is bytes, got {type(data).__name__}")
    data = bytes(data)
    if is_pickle(data):
        return load_format_0(data)
    if not data.startswith(b"PK"):
        raise ValueError(
            "not an agent checkpoint: neither a zip (format 1) nor a pickle (format 0)"
        )
    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
    except zipfile.BadZipFile as error:
        raise ValueError(f"not a readable checkpoint zip: {error}") from None
    with archive:
        manifest = _read_json(archive, "manifest.json")
        _check_manifest(manifest)
        agent = _build(manifest)
        state = _Reader(archive).decode(_read_json(archive, "state.json"), "state")
    try:
        agent.load_state_dict(state)
    except (AttributeError, KeyError, TypeError, ValueError) as error:
        raise ValueError(
            f"checkpoint state does not fit its {agent.name} agent: {_why(error)}"
        ) from None
    return agent


def _check_manifest(manifest: Any) -> None:
    if not isinstance(manifest, dict):
        raise ValueError("manifest.json must hold an object")
    if manifest.get("format") != FORMAT:
        raise ValueError(f"manifest.json: format {manifest.get('format')!r} is not {FORMAT!r}")
    version = manifest.get("version")
    if version != VERSION or isinstance(version, bool):
        raise ValueError(
            f"unknown checkpoint version {version!r}: this Coachable reads version {VERSION} "
            "(and format 0 pickles); a newer Coachable may have written it"
        )
    missing = [
        key
        for key in ("algorithm", "config", "observation_space", "n_actions", "seed", "episodes")
        if key not in manifest
    ]
    if missing:
        raise ValueError(f"manifest.json lacks {', '.join(missing)}")


def _build(manifest: dict[str, Any]) -> FusionAgent:
    from agents.registry import build_agent

    config = manifest["config"]
    try:
        if not isinstance(config, dict) or config.get("algorithm") != manifest["algorithm"]:
            raise ValueError(f"its config is not one of algorithm {manifest['algorithm']!r}")
        config = _with_traces_of_its_time(config)
        space = space_from_data(manifest["observation_space"])
        return build_agent(
            config,
            space,
            int(manifest["n_actions"]),
            seed=int(manifest["seed"]),
            episodes=manifest["episodes"],
        )
    except (AttributeError, KeyError, TypeError, ValueError) as error:
        raise ValueError(f"manifest.json: {_why(error)}") from None


def _with_traces_of_its_time(config: dict[str, Any]) -> dict[str, Any]:
    """A SARSA model saved before configurations named their traces goes on with replacing
    traces, the default it was trained with (accumulating ones are the default since)."""
    q = config.get("q")
    if isinstance(q, dict) and q.get("kind") == "sarsa" and "traces" not in q:
        return {**config, "q": {**q, "traces": "replacing"}}
    return config


def space_to_data(space: spaces.Space) -> dict[str, Any]:
    """An observation space as plain data (Discrete, MultiDiscrete or Box)."""
    if isinstance(space, spaces.Discrete):
        return {"kind": "discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, spaces.MultiDiscrete):
        return {
            "kind": "multi_discrete",
            "nvec": space.nvec.tolist(),
            "start": space.start.tolist(),
            "dtype": space.dtype.name,
        }
    if isinstance(space, spaces.Box):
        return {
            "kind": "box",
            "low": space.low.tolist(),
            "high": space.high.tolist(),
            "dtype": space.dtype.name,
        }
    raise ValueError(f"cannot save an observation space {space}")


def space_from_data(data: dict[str, Any]) -> spaces.Space:
    """The observation space :func:`space_to_data` described."""
    kind = data.get("kind") if isinstance(data, dict) else None
    if kind == "discrete":
        return spaces.Discrete(int(data["n"]), start=int(data["start"]))
    if kind == "multi_discrete":
        dtype = _numeric_dtype(data["dtype"])
        return spaces.MultiDiscrete(
            np.asarray(data["nvec"], dtype), dtype=dtype, start=np.asarray(data["start"], dtype)
        )
    if kind == "box":
        dtype = _numeric_dtype(data["dtype"])
        return spaces.Box(
            np.asarray(data["low"], dtype), np.asarray(data["high"], dtype), dtype=dtype
        )
    raise ValueError(f"unknown observation space {data!r}")


class _Writer:
    """Turns a state into JSON-able data, collecting its arrays and tensors as files."""

    def __init__(self) -> None:
        self.files: dict[str, bytes] = {}

    def _add(self, folder: str, suffix: str, content: bytes) -> str:
        name = f"{folder}/{len(self.files)}{suffix}"
        self.files[name] = content
        return name

    def encode(self, value: Any, where: str) -> Any:
        # numpy scalars first: np.float64 is also a Python float, and would lose its type.
        if isinstance(value, np.generic):
            if value.dtype.kind not in "biuf":
                raise TypeError(f"{where}: cannot save a {value.dtype} scalar")
            return {"__scalar__": value.dtype.name, "value": value.item()}
        if value is None or isinstance(value, bool | int | float | str):
            return value
        if isinstance(value, np.ndarray):
            if value.dtype.hasobject:
                raise TypeError(f"{where}: cannot save an array of Python objects")
            buffer = io.BytesIO()
            np.save(buffer, value, allow_pickle=False)
            return {"__array__": self._add("arrays", ".npy", buffer.getvalue())}
        if _holds(value, torch.Tensor) and not _holds(value, np.ndarray):
            buffer = io.BytesIO()
            torch.save(value, buffer)
            return {"__torch__": self._add("torch", ".pt", buffer.getvalue())}
        if isinstance(value, dict):
            out = {}
            for key, item in value.items():
                if not isinstance(key, str) or key in _TAGS:
                    raise TypeError(f"{where}: cannot save the key {key!r}")
                out[key] = self.encode(item, f"{where}.{key}")
            return out
        if isinstance(value, list | tuple):
            return [self.encode(item, f"{where}[{i}]") for i, item in enumerate(value)]
        raise TypeError(f"{where}: cannot save a {type(value).__name__}")


class _Reader:
    """Turns the data of ``state.json`` back into a state, reading arrays and tensors."""

    def __init__(self, archive: zipfile.ZipFile) -> None:
        self.archive = archive

    def _member(self, name: Any, folder: str) -> bytes:
        if not isinstance(name, str) or not name.startswith(f"{folder}/"):
            raise ValueError(f"state.json names {name!r}, not a file under {folder}/")
        try:
            return self.archive.read(name)
        except KeyError:
            raise ValueError(f"the checkpoint lacks {name}, which state.json names") from None

    def decode(self, value: Any, where: str) -> Any:
        if isinstance(value, list):
            return [self.decode(item, f"{where}[{i}]") for i, item in enumerate(value)]
        if not isinstance(value, dict):
            return value
        tag = next((t for t in _TAGS if t in value), None)
        if tag is None:
            return {key: self.decode(item, f"{where}.{key}") for key, item in value.items()}
        expected = {tag, "value"} if tag == "__scalar__" else {tag}
        if set(value) != expected:
            raise ValueError(f"{where}: {tag} needs exactly the keys {sorted(expected)}")
        if tag == "__scalar__":
            return _numeric_dtype(value[tag]).type(value["value"])
        name = value[tag]
        if tag == "__array__":
            content = self._member(name, "arrays")
            try:
                return np.lib.format.read_array(io.BytesIO(content), allow_pickle=False)
            except ValueError as error:
                raise ValueError(f"{name}: {error}") from None
        content = self._member(name, "torch")
        try:
            return torch.load(io.BytesIO(content), map_location="cpu", weights_only=True)
        except Exception as error:  # torch refuses in several ways; every one means bad data
            raise ValueError(f"{name} is not a tensors-only torch file: {error}") from None


def _holds(value: Any, kind: type) -> bool:
    if isinstance(value, kind):
        return True
    if isinstance(value, dict):
        return any(_holds(item, kind) for item in value.values())
    if isinstance(value, list | tuple):
        return any(_holds(item, kind) for item in value)
    return False


def _numeric_dtype(name: Any) -> np.dtype:
    try:
        dtype = np.dtype(name)
    except TypeError:
        raise ValueError(f"unknown dtype {name!r}") from None
    if dtype.kind not in "biuf":
        raise ValueError(f"dtype {name!r} is not a number type")
    return dtype


def _json(data: Any) -> bytes:
    return json.dumps(data, separators=(",", ":")).encode()


def _read_json(archive: zipfile.ZipFile, name: str) -> Any:
    try:
        return json.loads(archive.read(name))
    except KeyError:
        raise ValueError(f"the checkpoint has no {name}") from None
    except (ValueError, zipfile.BadZipFile) as error:
        raise ValueError(f"{name} is not readable JSON: {error}") from None


def _zip(files: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, content in files.items():
            info = zipfile.ZipInfo(name, date_time=_DATE)
            small = len(content) <= _STORED
            info.compress_type = zipfile.ZIP_DEFLATED if small else zipfile.ZIP_STORED
            info.create_system = 3
            info.external_attr = 0o644 << 16
            archive.writestr(info, content)
    return buffer.getvalue()


def _why(error: Exception) -> str:
    return f"missing {error}" if isinstance(error, KeyError) else str(error)
