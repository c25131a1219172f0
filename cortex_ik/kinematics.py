"""Forward kinematics and Jacobian of a serial chain of revolute joints, from a URDF.

:class:`Finger` wraps a :mod:`pytorch_kinematics` serial chain: the URDF is parsed once, the
chain's batched forward kinematics and Jacobian run on any leading batch shape, and the joint limits
live in buffers so that ``.to(device, dtype)`` and ``state_dict`` carry them. The default is the
Shadow Hand first finger of ``robots/shadow_ff.urdf`` (joint order FFJ4, FFJ3, FFJ2, FFJ1).

Fast path: pytorch_kinematics stays the parser and the reference, but its general tree FK costs ~0.25 ms
of Python per call whatever the batch. :class:`Finger` reads the serial chain's static frame offsets and
joint axes from the parsed pk chain once and evaluates the tip position and positional Jacobian as a
product of exponentials in a handful of pure tensor ops (Rodrigues rotations, cross products), equal to pk's
result to 1e-12 in float64 and differentiable (twice) by autograd. ``Finger(..., fast=False)`` uses pk.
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

from cortex_ik._validate import as_float_tensor, check_finite, check_last_dim

__all__ = ["Finger", "DEFAULT_URDF", "DEFAULT_TIP", "urdf_sha256"]

def _default_urdf() -> Path:
    # A checkout (or an editable install) has robots/ beside the package; a wheel ships it inside.
    here = Path(__file__).resolve().parent
    checkout = here.parent / "robots" / "shadow_ff.urdf"
    return checkout if checkout.is_file() else here / "robots" / "shadow_ff.urdf"


#: The Shadow Hand first finger shipped with the repository (``robots/shadow_ff.urdf``).
DEFAULT_URDF = _default_urdf()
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


def _serial_geometry(chain: pk.SerialChain, dtype) -> tuple[torch.Tensor, torch.Tensor, list[tuple[int, bool]]]:
    """Static offsets and joint axes of a serial chain, in chain order, read from pk's parsed chain.

    Returns:
        ``offsets`` (F, 4, 4): each frame's fixed transform from its parent (pk's link·joint offset);
        ``axes`` (n, 3): each revolute joint's unit axis in its own frame; ``plan``: per frame
        (joint index or −1 for fixed, whether the offset rotation is the identity).
    """
    offsets, axes, plan = [], [], []
    for frame in chain._serial_frames[1:]:  # frame 0 is the root: pk resets its offset to the identity
        off = chain._static_offsets[chain.frame_to_idx[frame.name]].detach().to(torch.float64).cpu()
        offsets.append(off)
        pure_shift = bool(torch.equal(off[:3, :3], torch.eye(3, dtype=torch.float64)))
        if frame.joint.joint_type == "revolute":
            plan.append((len(axes), pure_shift))
            axes.append(frame.joint.axis.detach().to(torch.float64).cpu())
        else:
            plan.append((-1, pure_shift))
    off_t = torch.stack(offsets).to(dtype) if offsets else torch.zeros(0, 4, 4, dtype=dtype)
    return off_t, torch.stack(axes).to(dtype), plan


def _skew(a: torch.Tensor) -> torch.Tensor:
    """(..., 3) → (..., 3, 3) cross-product matrices [a]×."""
    zero = torch.zeros_like(a[..., 0])
    x, y, z = a.unbind(-1)
    return torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(*a.shape[:-1], 3, 3)


def _check_tree(urdf: Path, data: bytes) -> None:
    """Refuse a URDF whose links do not form one tree (a link with two parents, a loop, no single root)."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise ValueError(f"urdf: {str(urdf)!r} is not a valid URDF (not well-formed XML: {exc})") from exc
    links = [el.get("name") for el in root.findall("link")]
    parents: dict[str, list[str]] = {}
    up: dict[str, str] = {}  # child link -> parent link
    for joint in root.findall("joint"):
        child, parent = joint.find("child"), joint.find("parent")
        if child is None or parent is None:
            raise ValueError(f"urdf: joint {joint.get('name')!r} in {urdf.name} lacks a parent or child link")
        parents.setdefault(child.get("link"), []).append(joint.get("name"))
        up[child.get("link")] = parent.get("link")
    for start in up:
        link, seen = start, set()
        while link in up:
            if link in seen:
                raise ValueError(f"urdf: {urdf.name} is not a serial tree: the joints loop through link {link!r}")
            seen.add(link)
            link = up[link]
    twice = {link: js for link, js in parents.items() if len(js) > 1}
    if twice:
        link, js = next(iter(twice.items()))
        raise ValueError(f"urdf: {urdf.name} is not a serial tree: link {link!r} is the child of joints {js}")
    roots = [link for link in links if link not in parents]
    if len(roots) != 1:
        raise ValueError(f"urdf: {urdf.name} is not a serial tree: expected one root link, got {roots or 'none'}")


def _load_chain(urdf: Path, tip: str) -> pk.SerialChain:
    if not urdf.is_file():
        raise ValueError(f"urdf: no such file {str(urdf)!r}")
    data = urdf.read_bytes()
    _check_tree(urdf, data)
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
        fast: evaluate FK and the Jacobian with the closed-form product of exponentials (default) rather
            than pytorch_kinematics' general tree code (the reference; same numbers to 1e-12 in float64).
        device, dtype: factory arguments, as for ``nn.Linear`` (default dtype: torch's default).

    Attributes:
        joint_names: movable joints from the root to the tip, in chain order.
        lower, upper: (n,) joint limits in radians (buffers).
        urdf_path, urdf_hash: the file and the SHA-256 of its bytes.

    The output dtype and device follow the module's (set them with ``.to``); inputs are cast to it.
    """

    def __init__(
        self, urdf: str | Path = DEFAULT_URDF, tip: str = DEFAULT_TIP, *, fast: bool = True, device=None, dtype=None
    ):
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
        self.fast = bool(fast)
        offsets, axes, self._plan = _serial_geometry(self._chain, dtype)
        # Not persistent: the URDF defines them, so state_dict stays (lower, upper) as before.
        self.register_buffer("_offset_rot", offsets[:, :3, :3].to(device), persistent=False)  # (F, 3, 3)
        self.register_buffer("_offset_pos", offsets[:, :3, 3].to(device), persistent=False)  # (F, 3)
        self.register_buffer("_axis", axes.to(device), persistent=False)  # (n, 3)
        self.register_buffer("_axis_skew", _skew(axes).to(device), persistent=False)  # (n, 3, 3) K = [a]×
        self.register_buffer("_axis_skew_t", _skew(axes).transpose(-1, -2).to(device), persistent=False)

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
        check_finite("q", q)  # NaN/inf in would mean NaN out; one ~5 µs check (skipped under vmap/compile)
        batch = q.shape[:-1]
        return q.reshape(-1, self.n_joints), batch

    def _tip(self, q: torch.Tensor) -> torch.Tensor:
        """Fingertip (N, 3) of (N, n) joint angles: the product of exponentials, evaluated tip first.

        p = T_1(q) ⋯ T_F(q) · 0 with T_f = (R_off, t_off)·exp(q_j [a_j]×) for a revolute frame (the offset
        alone for a fixed one). Going from the tip back to the root only a vector is rotated, never a 3×3
        matrix: v ← exp(q K) v = v + sin q K v + (1 − cos q) K² v (Rodrigues, K = [a]×), v ← R_off v + t_off.
        """
        s, c = torch.sin(q), 1.0 - torch.cos(q)  # (N, n)
        v = None  # (N, 3), or (3,) while no joint has acted yet
        for f in range(len(self._plan) - 1, -1, -1):
            j, pure_shift = self._plan[f]
            if j >= 0 and v is not None:
                kt = self._axis_skew_t[j]  # (3, 3) Kᵀ, so that v @ Kᵀ = (K v)ᵀ
                kv = v @ kt
                v = v + s[:, j, None] * kv + c[:, j, None] * (kv @ kt)
            if not pure_shift and v is not None:
                v = v @ self._offset_rot[f].T
            t = self._offset_pos[f]
            v = t if v is None else v + t
        if v is None:
            return q.new_zeros(q.shape[0], 3)
        return v.expand(q.shape[0], 3)

    def _tip_and_jacobian(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Fingertip (N, 3) and positional Jacobian (N, 3, n), root to tip.

        World rotation R and origin p are accumulated frame by frame, R ← R R_off exp(q K) with
        exp(q K) = I + sin q K + (1 − cos q) K² (Rodrigues); column i of the Jacobian is ω_i × (p_tip − o_i),
        with ω_i = R_i a_i the joint's world axis and o_i its world origin.
        """
        s, c = torch.sin(q), 1.0 - torch.cos(q)  # (N, n)
        rot = None  # (N, 3, 3) or (3, 3); None while it is the identity
        pos = None  # (N, 3) or (3,)
        origins, omegas = [], []
        for f, (j, pure_shift) in enumerate(self._plan):
            t = self._offset_pos[f]  # (3,)
            if rot is None:
                pos = t if pos is None else pos + t
            else:
                pos = pos + (rot @ t[:, None])[..., 0]
            if not pure_shift:
                rot = self._offset_rot[f] if rot is None else rot @ self._offset_rot[f]
            if j < 0:
                continue
            origins.append(pos)
            omegas.append(self._axis[j] if rot is None else (rot @ self._axis[j][:, None])[..., 0])
            k = self._axis_skew[j]
            sj, cj = s[:, j, None, None], c[:, j, None, None]
            if rot is None:
                rot = torch.eye(3, dtype=q.dtype, device=q.device) + sj * k + cj * (k @ k)
            else:
                rk = rot @ k
                rot = rot + sj * rk + cj * (rk @ k)
        n_rows = q.shape[0]
        tip = pos.expand(n_rows, 3)
        omega = torch.stack([w.expand(n_rows, 3) for w in omegas], dim=-1)  # (N, 3, n)
        origin = torch.stack([o.expand(n_rows, 3) for o in origins], dim=-1)  # (N, 3, n)
        return tip, torch.linalg.cross(omega, tip[..., None] - origin, dim=1)

    def fk(self, q) -> torch.Tensor:
        """Fingertip position.

        Args:
            q: (..., n) joint angles, rad.

        Returns:
            (..., 3) fingertip position in the root frame, metres.
        """
        flat, batch = self._prepare(q)
        if self.fast:
            pos = self._tip(flat)  # (N, 3)
        else:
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
        if self.fast:
            jac = self._tip_and_jacobian(flat)[1]  # (N, 3, n)
        else:
            jac = self._chain.jacobian(flat)[:, :3, :]  # (N, 3, n)
        return jac.reshape(*batch, 3, self.n_joints)

    def fk_and_jacobian(self, q) -> tuple[torch.Tensor, torch.Tensor]:
        """Fingertip position (..., 3), metres, and Jacobian (..., 3, n), m/rad, in one pass."""
        flat, batch = self._prepare(q)
        if self.fast:
            pos, jac = self._tip_and_jacobian(flat)
        else:
            jac, mat = self._chain.jacobian(flat, ret_eef_pose=True)
            pos, jac = mat[:, :3, 3], jac[:, :3, :]
        return pos.reshape(*batch, 3), jac.reshape(*batch, 3, self.n_joints)

    def clamp(self, q: torch.Tensor) -> torch.Tensor:
        """Clamp (..., n) joint angles to the limits."""
        return torch.maximum(torch.minimum(q, self.upper), self.lower)

    def extra_repr(self) -> str:
        return f"urdf={self.urdf_path.name!r}, tip={self.tip!r}, joints={self.joint_names}, fast={self.fast}"
