"""Forward kinematics and Jacobian of a serial chain of revolute joints, from a URDF.

:class:`Finger` wraps a :mod:`pytorch_kinematics` serial chain: the URDF is parsed once, the
chain's batched forward kinematics and Jacobian run on any leading batch shape, and the joint limits
live in buffers so that ``.to(device, dtype)`` and ``state_dict`` carry them. The default is the
Shadow Hand first finger of ``robots/shadow_ff.urdf`` (joint order FFJ4, FFJ3, FFJ2, FFJ1).
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import pytorch_kinematics as pk
import pytorch_kinematics.transforms as tf
import torch
from pytorch_kinematics.urdf_parser_py.urdf import URDF
from torch import nn

from cortex_ik._validate import as_float_tensor, check_last_dim

__all__ = ["Finger", "DEFAULT_URDF", "DEFAULT_TIP", "urdf_sha256"]

#: The Shadow Hand first finger shipped with the repository.
DEFAULT_URDF = Path(__file__).resolve().parent.parent / "robots" / "shadow_ff.urdf"
#: Its fingertip link.
DEFAULT_TIP = "rh_fftip"


def urdf_sha256(path: str | Path) -> str:
    """SHA-256 of a URDF file's bytes: the identity a checkpoint records for its robot."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _origin_transform(origin) -> tf.Transform3d:
    if origin is None:
        return tf.Transform3d(dtype=torch.float64)
    rpy = torch.tensor(origin.rpy, dtype=torch.float64)
    pos = torch.tensor(origin.xyz, dtype=torch.float64)
    return tf.Transform3d(rot=tf.quaternion_from_euler(rpy, "sxyz"), pos=pos, dtype=torch.float64)


def _exact_offsets(chain: pk.Chain, data: bytes) -> None:
    """Re-read every origin and axis in float64.

    pytorch_kinematics parses URDF origins in float32 whatever the chain's dtype (0.033 becomes
    0.032999999821), a 1e-8 m error that ``.to(float64)`` cannot undo. Re-read them with its own URDF
    parser and rebuild the chain's caches, so float64 kinematics are exact to rounding.
    """
    robot = URDF.from_xml_string(data)
    stack = [chain._root]
    while stack:
        frame = stack.pop()
        if frame.link is not None and frame.link.name in robot.link_map:
            frame.link.offset = _origin_transform(robot.link_map[frame.link.name].origin)
        if frame.joint is not None and frame.joint.name in robot.joint_map:
            joint = robot.joint_map[frame.joint.name]
            frame.joint.offset = _origin_transform(joint.origin)
            axis = torch.tensor(joint.axis if joint.axis is not None else (0.0, 0.0, 1.0), dtype=torch.float64)
            frame.joint.axis = axis / axis.norm()
        stack.extend(frame.children)
    chain.__init__(chain._root, dtype=torch.float64)


def _load_chain(urdf: Path, tip: str) -> pk.SerialChain:
    if not urdf.is_file():
        raise ValueError(f"urdf: no such file {str(urdf)!r}")
    data = urdf.read_bytes()
    try:
        full = pk.build_chain_from_urdf(data)
    except Exception as exc:  # lxml and the URDF parser raise many types; report one
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ValueError(f"urdf: {str(urdf)!r} is not a valid URDF ({first})") from exc
    _exact_offsets(full, data)
    links = full.get_frame_names(exclude_fixed=False)
    if tip not in links:
        shown = ", ".join(links[:12]) + (", ..." if len(links) > 12 else "")
        raise ValueError(f"tip: link {tip!r} is not in {urdf.name} (links: {shown})")
    chain = pk.SerialChain(full, tip, dtype=torch.float64)
    for frame in chain._serial_frames:
        joint = frame.joint
        if joint.joint_type == "fixed":
            continue
        if joint.joint_type != "revolute":
            raise ValueError(
                f"urdf: joint {joint.name!r} is {joint.joint_type}; the chain to {tip!r} must be revolute "
                "joints (with limits) and fixed joints only"
            )
        lim = joint.limits
        if lim is None or not all(math.isfinite(v) for v in lim) or lim[0] >= lim[1]:
            raise ValueError(f"urdf: joint {joint.name!r} has no finite lower < upper limits, got {lim}")
    if chain.n_joints == 0:
        raise ValueError(f"urdf: the chain from the root to {tip!r} has no movable joint")
    return chain


class Finger(nn.Module):
    """A serial revolute chain's fingertip position and positional Jacobian.

    Args:
        urdf: path of the URDF file (default: ``robots/shadow_ff.urdf``).
        tip: name of the end link whose origin is the fingertip (default ``rh_fftip``).
        device, dtype: factory arguments, as for ``nn.Linear`` (default dtype: torch's default).

    Attributes:
        joint_names: movable joints from the root to the tip, in chain order.
        lower, upper: (n,) joint limits in radians (buffers).
        urdf_path, urdf_hash: the file and the SHA-256 of its bytes.

    The output dtype and device follow the module's (set them with ``.to``); inputs are cast to it.
    """

    def __init__(self, urdf: str | Path = DEFAULT_URDF, tip: str = DEFAULT_TIP, *, device=None, dtype=None):
        super().__init__()
        self.urdf_path = Path(urdf)
        self.tip = tip
        dtype = dtype or torch.get_default_dtype()
        self._chain = _load_chain(self.urdf_path, tip).to(dtype=dtype, device=device)
        self.urdf_hash = urdf_sha256(self.urdf_path)
        self.joint_names: list[str] = list(self._chain.get_joint_parameter_names())
        lo, hi = self._chain.get_joint_limits()
        self.register_buffer("lower", torch.tensor(lo, dtype=dtype, device=device))
        self.register_buffer("upper", torch.tensor(hi, dtype=dtype, device=device))

    @property
    def n_joints(self) -> int:
        """Number of movable joints n."""
        return len(self.joint_names)

    def _apply(self, fn, recurse=True):
        # Buffers move with nn.Module; the pytorch_kinematics chain is not a module, so follow them.
        out = super()._apply(fn, recurse)
        self._chain = self._chain.to(dtype=self.lower.dtype, device=self.lower.device)
        return out

    def _prepare(self, q) -> tuple[torch.Tensor, tuple[int, ...]]:
        q = as_float_tensor("q", q)
        check_last_dim("q", q, self.n_joints, "joint angles in rad, order " + ", ".join(self.joint_names))
        q = q.to(dtype=self.lower.dtype, device=self.lower.device)
        batch = q.shape[:-1]
        return q.reshape(-1, self.n_joints), batch

    def fk(self, q) -> torch.Tensor:
        """Fingertip position.

        Args:
            q: (..., n) joint angles, rad.

        Returns:
            (..., 3) fingertip position in the root frame, metres.
        """
        flat, batch = self._prepare(q)
        pos = self._chain.forward_kinematics(flat).get_matrix()[:, :3, 3]  # (N, 3)
        return pos.reshape(*batch, 3)

    def jacobian(self, q) -> torch.Tensor:
        """Positional Jacobian d(tip)/dq.

        Args:
            q: (..., n) joint angles, rad.

        Returns:
            (..., 3, n) in metres per radian, root frame.
        """
        flat, batch = self._prepare(q)
        jac = self._chain.jacobian(flat)[:, :3, :]  # (N, 3, n)
        return jac.reshape(*batch, 3, self.n_joints)

    def clamp(self, q: torch.Tensor) -> torch.Tensor:
        """Clamp (..., n) joint angles to the limits."""
        return torch.maximum(torch.minimum(q, self.upper), self.lower)

    def extra_repr(self) -> str:
        return f"urdf={self.urdf_path.name!r}, tip={self.tip!r}, joints={self.joint_names}"
