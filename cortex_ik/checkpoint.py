"""Checkpoints: atomic, self-describing, and safe to load (``torch.load(weights_only=True)``).

A checkpoint is a plain dict of tensors, numbers, strings, lists and dicts, so loading it can never run
code. It records the run's config, the SHA-256 of the URDF it was trained on, the hand it was trained for (tips,
base, every actuated joint by name, the start posture), the library and torch versions, the networks (one per
finger, stacked), the evaluation history and the last loss. What only resuming needs — the learner's normal
equations and optimiser state, the babbling postures, the RNG states (:data:`RESUME_STATE_KEYS`) — is kept in a
resume file beside it, named in the checkpoint with its sha256, so loading a model reads a small file. A
one-finger checkpoint is a one-tip hand's; files of the earlier formats still load (format 3 still resumes).

It is written to a temporary file beside the target, flushed to disk and renamed into place, so a crash at
any moment leaves either the previous checkpoint or the new one, never a half-written file.
"""

from __future__ import annotations

import copy
import hashlib
import io
import os
import tempfile
import threading
import time
from dataclasses import asdict
from pathlib import Path

import torch

from cortex_ik.direct import DirectNet, forward_model_net
from cortex_ik.kinematics import DEFAULT_URDF, RobotModel

__all__ = ["FORMAT", "RESUME_STATE_KEYS", "save_checkpoint", "CheckpointWriter", "load_checkpoint", "resume_files",
           "hand_and_net", "hand_forward_net", "limit_plan", "finger_and_net", "plant_and_net", "plant_forward_net",
           "plant_position_net", "plant_joint_response", "babbled_posture_memory",
           "plant_kind", "atomic_write_bytes", "json_ready", "write_json"]

#: Identifies the layout; bump it when the layout changes. Format 3 added the ``plant`` record; format 4 moves the
#: state only resuming needs into a resume file beside the checkpoint (:data:`RESUME_STATE_KEYS`).
FORMAT = "cortex_ik.checkpoint/4"
#: Earlier layouts that :func:`load_checkpoint` still reads (converted to :data:`FORMAT`; format 3 kept its resume
#: state inside the checkpoint, and still resumes).
OLD_FORMATS = ("cortex_ik.checkpoint/1", "cortex_ik.checkpoint/2", "cortex_ik.checkpoint/3")
#: The layout of a resume file.
RESUME_FORMAT = "cortex_ik.resume/1"
#: The parts of :meth:`cortex_ik.training.Trainer.state_dict` that only resuming needs: the learners' normal
#: equations (most of the bytes: ΦᵀΦ per finger) and optimiser state, the babbling postures and the RNG states.
RESUME_STATE_KEYS = ("learner", "babbler", "babbler_x", "generator", "torch_rng_state", "forward_learner",
                     "position_learner")
_REQUIRED = ("format", "config", "net", "net_args", "urdf_hash", "joint_names", "tips")


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, then rename it into place."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"output: {str(path)!r} is a folder; expected a file name")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), 0o666 & ~_umask())  # mkstemp makes 0600; give what open() would
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def json_ready(obj):
    """Tensors, numpy values and paths → plain JSON types; NaN/inf → None (strict JSON)."""
    import math

    import numpy as np

    if isinstance(obj, torch.Tensor):
        obj = obj.detach().cpu().tolist()
    if isinstance(obj, np.ndarray):
        obj = obj.tolist()
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, dict):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json(path: str | Path, obj) -> Path:
    """Write ``obj`` (see :func:`json_ready`) as indented strict JSON, atomically."""
    import json

    atomic_write_bytes(path, (json.dumps(json_ready(obj), indent=2, allow_nan=False) + "\n").encode())
    return Path(path)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _to_cpu(obj):
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    if isinstance(obj, dict):
        return {k: _to_cpu(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_cpu(v) for v in obj]
    return obj


def _serialise(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(_to_cpu(obj), buf)
    return buf.getvalue()


def resume_files(path: str | Path) -> list[Path]:
    """The resume files of checkpoint ``path`` in its folder (``<stem>.resume-<movements>.pt``), oldest first."""
    path = Path(path)
    return sorted(path.parent.glob(f"{path.stem}.resume-*.pt"))


def save_checkpoint(path: str | Path, trainer, *, metrics: dict | None = None, resume_state: bool = True) -> None:
    """Save a :class:`~cortex_ik.training.Trainer` to ``path`` atomically: the model, and beside it its resume state.

    ``path`` gets what using the model needs (the networks, the plant or hand, the config, the evaluation history:
    small). Unless ``resume_state`` is False, the state only resuming needs (:data:`RESUME_STATE_KEYS`) goes to
    ``<stem>.resume-<movements>.pt`` beside it, written first; the checkpoint records its name and sha256, and
    the older resume files of this checkpoint are removed only once the new checkpoint is in place, so a crash at
    any moment leaves a checkpoint whose resume file exists. :class:`CheckpointWriter` does the same in the
    background while a run goes on.
    """
    path = _checkpoint_path(path)
    _write_checkpoint(path, *_checkpoint_payload(trainer, metrics, resume_state))


def _checkpoint_path(path: str | Path) -> Path:
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"output: {str(path)!r} is a folder; expected a file name")
    return path


def _checkpoint_payload(trainer, metrics: dict | None, resume_state: bool) -> tuple[dict, dict | None, int]:
    """(the checkpoint's dict, the resume state's or None, movements): CPU copies, independent of the trainer."""
    from cortex_ik import __version__

    net, hand = trainer.net, trainer.hand
    plant = getattr(trainer, "plant", None)
    if plant is not None:
        from cortex_ik.plant import plant_record

        record = plant_record(plant, trainer.config.model)
        identity = {"urdf_hash": record["sha256"], "urdf_name": Path(record["path"]).name, "tips": list(plant.tips),
                    "base": record["base"], "joint_names": list(plant.command_names), "start_rad": record["start"],
                    "plant": record}
    else:
        identity = {"urdf_hash": hand.urdf_hash, "urdf_name": hand.urdf_path.name, "tips": list(hand.tips),
                    "base": hand.base, "joint_names": list(hand.joint_names),
                    "start_rad": hand.pack(trainer.q0),  # (n,) by joint_names
                    "plant": {"kind": "urdf"}}
    full = trainer.state_dict()  # config, net, learner, babbler, RNG states, history, last_loss, movements
    resume = {k: full.pop(k) for k in RESUME_STATE_KEYS if k in full}
    state = {
        **full,
        "format": FORMAT,
        "config": asdict(trainer.config),
        "net_args": {"n_basis": net.n_basis, "shared_context": net.shared_context, "width": net.width},
        **identity,
        "versions": {"cortex_ik": str(__version__), "torch": str(torch.__version__)},  # plain str: weights_only
        "metrics": metrics or {},
        "resume": None,
    }
    movements = int(trainer.movements)
    resume = {"format": RESUME_FORMAT, "movements": movements, **resume} if resume_state else None
    # Copies: the trainer goes on changing its tensors in place while a background writer serialises these.
    return copy.deepcopy(_to_cpu(state)), copy.deepcopy(_to_cpu(resume)), movements


def _write_checkpoint(path: Path, state: dict, resume: dict | None, movements: int) -> None:
    """Write a :func:`_checkpoint_payload` (the resume file first, then the checkpoint naming it), atomically."""
    keep = None
    if resume is not None:
        keep = path.parent / f"{path.stem}.resume-{movements:09d}.pt"
        data = _serialise(resume)
        atomic_write_bytes(keep, data)
        state = {**state, "resume": {"file": keep.name, "sha256": hashlib.sha256(data).hexdigest(),
                                     "bytes": len(data)}}
    atomic_write_bytes(path, _serialise(state))
    for old in resume_files(path):
        if keep is None or old.name != keep.name:
            old.unlink(missing_ok=True)


class CheckpointWriter:
    """Checkpoints of a running trainer, written one at a time, in order, in a background thread.

    :meth:`save` copies what the checkpoint holds (a hand's normal equations: tens of MB, copied in milliseconds)
    and returns while a thread serialises, hashes and writes it as :func:`save_checkpoint` does; the next
    :meth:`save` or :meth:`wait` waits for that write and raises its error, if any. The files on disk are always a
    complete checkpoint and its resume file, the previous or the new one.

    Args:
        path: the checkpoint file.
        resume_state: as for :func:`save_checkpoint`.
        background: False writes in :meth:`save` itself.

    Attributes:
        saved_movements: the movements of the last checkpoint completely written (None before the first).
        blocked_s: seconds the caller spent in :meth:`save` and :meth:`wait` (copying, and waiting for a write).
    """

    def __init__(self, path: str | Path, *, resume_state: bool = True, background: bool = True):
        self.path = _checkpoint_path(path)
        self.resume_state = bool(resume_state)
        self.background = bool(background)
        self.saved_movements = None
        self.blocked_s = 0.0
        self._thread = None
        self._error = None

    def save(self, trainer, *, metrics: dict | None = None) -> None:
        """Checkpoint ``trainer`` as it is now (written in the background unless ``background`` is False)."""
        t = time.perf_counter()
        try:
            payload = _checkpoint_payload(trainer, metrics, self.resume_state)
            self._join()
            if self.background:
                self._thread = threading.Thread(target=self._write, args=payload, name="cortex_ik-checkpoint")
                self._thread.start()
            else:
                self._write(*payload)
                self._raise()
        finally:
            self.blocked_s += time.perf_counter() - t

    def wait(self) -> None:
        """Wait until every checkpoint saved so far is on disk; raise the error of a write that failed."""
        t = time.perf_counter()
        try:
            self._join()
        finally:
            self.blocked_s += time.perf_counter() - t

    def _join(self) -> None:
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        self._raise()

    def _raise(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def _write(self, state: dict, resume: dict | None, movements: int) -> None:
        try:
            _write_checkpoint(self.path, state, resume, movements)
            self.saved_movements = movements
        except BaseException as exc:  # handed to the caller's next save() or wait()
            self._error = exc


def _with_resume_state(path: Path, ckpt: dict) -> dict:
    """``ckpt`` with its resume state (from its resume file; format 3 kept it inside)."""
    if all(k in ckpt for k in ("learner", "babbler", "generator")):
        return ckpt
    record = ckpt.get("resume")
    if not isinstance(record, dict) or "file" not in record:
        raise ValueError(f"checkpoint: {str(path)!r} was saved without its resume state "
                         "(train/babble.py --no-resume-state): it loads as a model, but cannot be resumed")
    file = path.parent / str(record["file"])
    if not file.is_file():
        raise ValueError(f"checkpoint: {str(path)!r} cannot be resumed: its resume state {str(file)!r} is missing")
    data = file.read_bytes()
    if hashlib.sha256(data).hexdigest() != record.get("sha256"):
        raise ValueError(f"checkpoint: {str(file)!r} is not the resume state of {str(path)!r} (its sha256 differs)")
    try:
        resume = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        raise ValueError(f"checkpoint: resume state {str(file)!r} is corrupt ({first})") from exc
    if not isinstance(resume, dict) or resume.get("format") != RESUME_FORMAT:
        raise ValueError(f"checkpoint: {str(file)!r} is not a {RESUME_FORMAT} file")
    return {**ckpt, **{k: v for k, v in resume.items() if k in RESUME_STATE_KEYS}}


def _upgrade(ckpt: dict) -> dict:
    """A format-1 (one finger, before hands), format-2 (before plants) or format-3 (resume state inside) checkpoint
    in the current layout."""
    ckpt = dict(ckpt)
    if ckpt.get("format") == "cortex_ik.checkpoint/3":
        ckpt["format"] = FORMAT
        return ckpt  # its resume state, if any, stays inside (load_checkpoint(..., resume_state=True) takes it)
    if ckpt.get("format") == "cortex_ik.checkpoint/2":
        ckpt["plant"] = {"kind": "urdf"}
        ckpt["format"] = FORMAT
        return ckpt
    config = dict(ckpt.get("config", {}))
    tip = ckpt.get("tip", config.get("tip"))
    if "tip" in config:
        config["tips"] = [config.pop("tip")]
    ckpt["config"] = config
    ckpt["tips"] = [tip]
    net = ckpt.get("net")
    if isinstance(net, dict) and all(isinstance(v, torch.Tensor) for v in net.values()):
        net = {k: v[None] for k, v in net.items()}  # the one finger's axis
        if "lower" in net:
            net["joint_mask"] = torch.ones(net["lower"].shape, dtype=torch.bool)
        ckpt["net"] = net
    for key in ("learner", "babbler", "babbler_x", "generator", "history"):
        ckpt.pop(key, None)  # the training state of format 1 cannot resume in format 2
    ckpt["format"] = FORMAT
    return ckpt


def load_checkpoint(path: str | Path, *, resume_state: bool = False) -> dict:
    """Load and check a checkpoint dict (on the CPU) without executing any code from it.

    Args:
        path: the checkpoint file.
        resume_state: also load the state only resuming needs (from the resume file beside it), for
            :meth:`cortex_ik.training.Trainer.from_checkpoint`. Using the model never reads it.

    Raises:
        ValueError: the file is missing, truncated, corrupt, or not a cortex_ik checkpoint; with ``resume_state``,
            a checkpoint saved without its resume state, or a missing or foreign resume file.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"checkpoint: {str(path)!r} is a folder; expected a checkpoint file such as checkpoint.pt")
    if not path.is_file():
        raise ValueError(f"checkpoint: no such file {str(path)!r}")
    # Files written before the versions were stored as plain str hold a TorchVersion (a str subclass);
    # allow-listing that one harmless class keeps them loadable. Nothing else outside the weights_only
    # set of tensors and plain containers is accepted.
    from torch.torch_version import TorchVersion

    try:
        with torch.serialization.safe_globals([TorchVersion]):
            ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # unpickling errors come in many types; all mean the same here
        text = str(exc)
        if "Weights only load failed" in text and "unsupported global" in text.lower():
            detail = next((ln.strip() for ln in text.splitlines() if "unsupported global" in ln.lower()), "")[:200]
            raise ValueError(
                f"checkpoint: {str(path)!r} refused: it holds Python objects beyond tensors and plain data, "
                f"which could run code when loaded ({detail})"
            ) from exc
        with path.open("rb") as f:
            head = f.read(4)
        if head and head != b"PK\x03\x04":  # not the zip archive torch.save writes: JSON, text, another format
            raise ValueError(f"checkpoint: {str(path)!r} is not a checkpoint file (it is not the zip archive "
                             f"torch.save writes; babble.py writes checkpoint.pt)") from exc
        first = (text.strip().splitlines() or [type(exc).__name__])[0].split(". ")[0][:200]
        raise ValueError(f"checkpoint: {str(path)!r} is truncated or corrupt ({first})") from exc
    if isinstance(ckpt, dict) and ckpt.get("format") in OLD_FORMATS:
        ckpt = _upgrade(ckpt)
    if isinstance(ckpt, dict) and ckpt.get("format") == RESUME_FORMAT:
        model = path.name.split(".resume-")[0] + ".pt"
        raise ValueError(f"checkpoint: {str(path)!r} is a resume file, which only resuming reads; load the "
                         f"model {model!r} beside it")
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise ValueError(f"checkpoint: {str(path)!r} is not a {FORMAT} file")
    missing = [k for k in _REQUIRED if k not in ckpt]
    if missing:
        raise ValueError(f"checkpoint: {str(path)!r} lacks {', '.join(missing)}")
    if not isinstance(ckpt["net"], dict) or not all(isinstance(v, torch.Tensor) for v in ckpt["net"].values()):
        raise ValueError(f"checkpoint: {str(path)!r} holds no network weights (net is not a dict of tensors)")
    if not isinstance(ckpt["config"], dict) or not isinstance(ckpt["net_args"], dict):
        raise ValueError(f"checkpoint: {str(path)!r} is corrupt (config or net_args is not a dict)")
    ckpt.setdefault("plant", {"kind": "urdf"})
    return _with_resume_state(path, ckpt) if resume_state else ckpt


def plant_kind(ckpt: dict) -> str:
    """``"urdf"``, ``"mujoco"`` or ``"user"``: the plant a checkpoint was trained on."""
    return str((ckpt.get("plant") or {}).get("kind", "urdf"))


def plant_and_net(ckpt: dict, *, path: str | Path | None = None, batch: int = 1, device=None, dtype=None):
    """Re-create the command plant of a checkpoint (``mujoco`` or ``user``) and its trained network.

    Args:
        ckpt: from :func:`load_checkpoint`.
        path: the model file (default the one the checkpoint names); its sha256 must equal the checkpoint's.
        batch: instances of the plant.

    Returns:
        ``(plant, net)``: a :class:`~cortex_ik.plant.Plant` and its network (sensed joints → commands).

    Raises:
        ValueError: a URDF checkpoint, a missing or changed model file, or weights that do not fit.
    """
    from cortex_ik.plant import check_plant_record, make_plant

    record = ckpt.get("plant") or {}
    kind = plant_kind(ckpt)
    if kind == "urdf":
        raise ValueError("checkpoint: trained on a URDF hand, not a command plant (use hand_and_net)")
    path = Path(path if path is not None else record.get("path", ""))
    if not path.is_file():
        flag = "--mjcf" if kind == "mujoco" else "--plant"
        raise ValueError(f"{flag}: the checkpoint's model file {str(path)!r} does not exist; name it with {flag}")
    from cortex_ik.plant import file_sha256

    if file_sha256(path) != record.get("sha256"):
        raise ValueError(f"plant: {str(path)!r} (sha256 {file_sha256(path)[:12]}…) is not the model file this "
                         f"checkpoint was trained on (sha256 {str(record.get('sha256'))[:12]}…)")
    state = ckpt["net"]
    dtype = dtype or state["w"].dtype
    cfg = ckpt["config"]
    plant = make_plant(kind, path, batch, tips=record.get("tips"), base=record.get("base"),
                       start=cfg.get("start") or None, dtype=dtype, device=device)
    check_plant_record(record, plant)
    plant.set_proprio_range(record["proprio_lower"], record["proprio_upper"])
    net = DirectNet(plant.proprio_lower, plant.proprio_upper, joint_mask=plant.proprio_mask,
                    output_mask=plant.command_mask, device=device, dtype=dtype, **ckpt["net_args"])
    _load_weights(net, state, dtype, "network")
    return plant, net


def _load_weights(net, state: dict, dtype, what: str) -> None:
    """Load a checkpoint's ``state`` into ``net``, floating-point tensors cast to ``dtype``; weights that do not fit
    are a ``ValueError`` naming ``what`` ("network", "forward-model", ...)."""
    try:
        net.load_state_dict({k: v.to(dtype) if v.is_floating_point() else v for k, v in state.items()})
    except RuntimeError as exc:
        raise ValueError(f"checkpoint: {what} weights do not fit ({str(exc).splitlines()[0]})") from exc


def plant_forward_net(ckpt: dict, plant, *, device=None, dtype=None):
    """The forward model Δx ≈ A(θ)Δu babbled alongside a command plant's network, or None if the run had none.

    Args:
        ckpt: from :func:`load_checkpoint`. plant: its plant (:func:`plant_and_net`).

    Raises:
        ValueError: weights that do not fit the plant.
    """
    return _forward_net(ckpt, plant.proprio_lower, plant.proprio_upper, plant.proprio_mask,
                        plant.command_mask.shape[-1], device=device, dtype=dtype)


def plant_position_net(ckpt: dict, plant, *, device=None, dtype=None):
    """The model of where the fingertips are over the sensed joints, x ≈ P(θ), that a command plant's run babbles
    alongside its network (:class:`~cortex_ik.direct.PositionModel`, for ``reach_plant(..., internal_model=P)``),
    or None if the run had none (runs saved before it, or ``position_model=False``).

    Raises:
        ValueError: weights that do not fit the plant.
    """
    from cortex_ik.direct import position_model_net

    state = ckpt.get("position_net")
    if not isinstance(state, dict):
        return None
    dtype = dtype or state["w"].dtype
    basis, order = _position_basis(ckpt)
    args = {"order": order} if basis == "fourier" else {"n_basis": int(state["mu"].shape[-2]),
                                                        "width": ckpt["net_args"].get("width", 1.0)}
    net = position_model_net(basis, plant.proprio_lower, plant.proprio_upper, joint_mask=plant.proprio_mask,
                             device=device, dtype=dtype, **args)
    _load_weights(net, state, dtype, "position-model")
    return net


def plant_joint_response(ckpt: dict, plant, *, device=None, dtype=None) -> torch.Tensor | None:
    """(F, W, U) how a command plant's sensed joints follow its commands, θ ≈ S u + b, as the run's babbling fitted
    it (:class:`~cortex_ik.plant_reach.JointResponseLearner`; what :func:`~cortex_ik.plant_reach.position_controller`
    takes as ``response``), or None for a run saved before it (2026-12-24) or before its first movement, whose S
    :func:`~cortex_ik.plant_reach.learned_joint_response` fits by sensing instead.

    Raises:
        ValueError: a state that does not fit the plant.
    """
    from cortex_ik.plant_reach import JointResponseLearner

    state = ckpt.get("joint_response")
    if not isinstance(state, dict) or not state.get("count"):
        return None
    learner = JointResponseLearner(plant.command_mask, plant.proprio_mask)
    learner.load_state_dict(state)
    return learner.solve().to(dtype=dtype or plant.dtype, device=device or plant.device)


def babbled_posture_memory(ckpt: dict, plant, *, device=None, dtype=None):
    """``(commands (M, F, U), sensed joints (M, F, W), sensed fingertips (M, F, 3))``: a uniform sample of a command
    plant's babbling movements, each held command with what was sensed at the end of its hold
    (:class:`~cortex_ik.plant_reach.PostureMemory`, M ≤ 1,024), the memory that
    :func:`~cortex_ik.plant_reach.reach_plant`'s corrective submovements start from when it is passed as ``memory``;
    or None for a run saved before it (2026-12-24) or before its first movement, whose memory
    :func:`~cortex_ik.plant_reach.plant_posture_memory` senses instead.

    Raises:
        ValueError: a state that does not fit the plant.
    """
    from cortex_ik.plant_reach import PostureMemory

    state = ckpt.get("posture_memory")
    if not isinstance(state, dict) or not state.get("seen"):
        return None
    memory = PostureMemory(plant.command_mask, plant.proprio_mask, size=int(state.get("size", 1)))
    memory.load_state_dict(state)
    return tuple(t.to(dtype=dtype or plant.dtype, device=device or plant.device) for t in memory.memory())


def _forward_net(ckpt: dict, lower, upper, mask, n_space: int, *, device=None, dtype=None):
    """A checkpoint's forward model over joints (lower, upper, mask) with ``n_space`` inputs, or None."""
    state = ckpt.get("forward_net")
    if not isinstance(state, dict):
        return None
    dtype = dtype or state["w"].dtype
    args = {k: v for k, v in ckpt["net_args"].items() if k != "shared_context"}
    if isinstance(state.get("mu"), torch.Tensor) and state["mu"].ndim >= 2:
        args["n_basis"] = int(state["mu"].shape[-2])  # its own K (``forward_basis``), not G's
    kind = (ckpt.get("config") or {}).get("forward_kind")
    basis, order = _position_basis(ckpt)
    if kind == "position" and basis == "fourier":
        args = {}  # no Gaussian units
    net = forward_model_net(kind, lower, upper, n_space=n_space, joint_mask=mask, device=device, dtype=dtype,
                            basis=basis, order=order, **args)
    _load_weights(net, state, dtype, "forward-model")
    return net


def _position_basis(ckpt: dict) -> tuple[str, int]:
    """A run's position-model basis and Fourier order (``BabbleConfig.position_basis``; "gaussian" before it)."""
    config = ckpt.get("config") or {}
    return config.get("position_basis") or "gaussian", int(config.get("fourier_order") or 1)


def limit_plan(ckpt: dict | None) -> dict:
    """How a run's evaluations planned around joints blocked at a limit: ``{"limit_method", "limit_model"}``
    (:class:`~cortex_ik.training.BabbleConfig`; runs saved before these fields, and no checkpoint at all, project
    with G's own model)."""
    from cortex_ik.training import SAVED_BEFORE_LIMIT_PLAN

    config = (ckpt or {}).get("config") or {}
    return {k: config.get(k) or default for k, default in SAVED_BEFORE_LIMIT_PLAN.items()}


def hand_forward_net(ckpt: dict, hand, *, device=None, dtype=None):
    """The forward model Δx ≈ A(θ)Δθ babbled alongside a URDF hand's network (:func:`hand_and_net`), or None if the
    run had none (a :class:`~cortex_ik.direct.PositionModel` if it learned the fingertip's position, whose call is
    A(θ) all the same).

    Raises:
        ValueError: weights that do not fit the hand.
    """
    return _forward_net(ckpt, hand.lower, hand.upper, hand.joint_mask, hand.width, device=device, dtype=dtype)


def hand_and_net(ckpt: dict, *, urdf: str | Path | None = None, device=None, dtype=None):
    """Rebuild the :class:`~cortex_ik.hand.Hand`, its trained :class:`DirectNet` and start posture of a checkpoint.

    Args:
        ckpt: from :func:`load_checkpoint`.
        urdf: the robot file; default the one named in the checkpoint's config, else the shipped finger.
            Its SHA-256 must equal the checkpoint's.
        device, dtype: where to build them (default: CPU, the dtype trained in).

    Returns:
        ``(hand, net, q0)``: the hand, the hand network (one finger per tip) and the (F, W) start posture, rad.

    Raises:
        ValueError: the URDF differs from the one the checkpoint was trained on, or the weights do not fit.
    """
    from cortex_ik import protocol
    from cortex_ik.hand import Hand

    if plant_kind(ckpt) != "urdf":
        raise ValueError(f"checkpoint: trained on a {plant_kind(ckpt)} plant, which has no URDF model to solve IK "
                         "with; its reaches run in the plant (eval/reach.py, cortex_ik.plant_reach.reach_plant)")
    cfg = ckpt["config"]
    if urdf is None:
        urdf = Path(cfg.get("urdf", DEFAULT_URDF))
        if not urdf.is_file():
            urdf = DEFAULT_URDF
    urdf = Path(urdf)
    if not urdf.is_file():
        raise ValueError(f"urdf: no such file {str(urdf)!r}")
    model = RobotModel(urdf)
    if model.sha256 != ckpt["urdf_hash"]:
        raise ValueError(
            f"urdf: {str(urdf)!r} (sha256 {model.sha256[:12]}…) is not the URDF this checkpoint was trained on "
            f"(sha256 {ckpt['urdf_hash'][:12]}…)"
        )
    state = ckpt["net"]
    if "w" not in state or not state["w"].is_floating_point():
        raise ValueError("checkpoint: network weights lack a floating-point 'w'")
    dtype = dtype or state["w"].dtype
    hand = Hand(urdf, list(ckpt["tips"]), base=ckpt.get("base"), model=model, device=device, dtype=dtype)
    if list(ckpt["joint_names"]) != hand.joint_names:
        raise ValueError(
            f"checkpoint: trained for joints {list(ckpt['joint_names'])}, the hand has {hand.joint_names}"
        )
    unknown = sorted(set(ckpt["net_args"]) - {"n_basis", "shared_context", "width"})
    if unknown:
        raise ValueError(f"checkpoint: net_args has unknown field(s) {', '.join(map(str, unknown))}")
    net = DirectNet(hand.lower, hand.upper, joint_mask=hand.joint_mask, device=device, dtype=dtype,
                    **ckpt["net_args"])
    _load_weights(net, state, dtype, "network")
    for name, p in net.named_parameters():
        if not bool(torch.isfinite(p).all()):
            raise ValueError(f"checkpoint: network parameter {name} holds NaN/inf")
    start = ckpt.get("start_rad")
    if isinstance(start, torch.Tensor) and start.shape == (hand.n_joints,):
        q0 = hand.unpack(start.to(dtype=hand.lower.dtype, device=hand.lower.device))
    else:
        q0 = protocol.start_from_names(hand, cfg.get("start") or {}, name="start")
    return hand, net, q0


def finger_and_net(ckpt: dict, *, urdf: str | Path | None = None, device=None, dtype=None):
    """The :class:`~cortex_ik.kinematics.Finger` and single-finger :class:`DirectNet` of a one-finger checkpoint.

    The paper's evaluation scripts reproduce the one-finger model; they take this form (see :func:`hand_and_net`).

    Raises:
        ValueError: as :func:`hand_and_net`, or a checkpoint of several fingers.
    """
    hand, net, _ = hand_and_net(ckpt, urdf=urdf, device=device, dtype=dtype)
    if hand.n_fingers != 1:
        raise ValueError(f"checkpoint: holds {hand.n_fingers} fingers ({', '.join(hand.tips)}); this needs a "
                         "one-finger checkpoint")
    return hand.fingers[0], net.finger(0)
