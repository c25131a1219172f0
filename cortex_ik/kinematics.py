"""Forward kinematics and Jacobian of the serial chains of a URDF tree, parsed once.

:class:`RobotModel` is the static robot (Pinocchio's *model*, kept apart from per-evaluation data): the URDF is
read once with :mod:`pytorch_kinematics` (origins re-read in float64), its joint tree, limits and ``<mimic>``
tags are indexed, and any base → tip serial chain can be taken from it. Every access to pytorch_kinematics'
private state lives in this module.

:class:`Finger` is one such chain: joint angles of its *actuated* joints (..., n) → tip position (..., 3) and
positional Jacobian (..., 3, n), in the base link's frame. Mimic joints follow their driver,
``q_mimic = multiplier · q_driver + offset``: the chain's path angles are the affine map ``q_path = M q + b`` of
the actuated angles, and the Jacobian folds the mimic columns into the drivers' (``J = J_path M``). A driver's
range narrows to what its mimics' limits allow.

Fast path: pytorch_kinematics stays the parser and the reference (``fast=False``), but its general tree FK costs
~0.25 ms of Python per call whatever the batch. The chain's fixed frames are merged into one static offset per
joint (plus the tip's), and the tip position and Jacobian are a product of exponentials in a handful of tensor ops
(Rodrigues rotations, cross products), equal to pk's result to 1e-12 in float64 and differentiable (twice).
The geometry tensors may carry a leading finger axis; the same functions then evaluate several padded chains at
once on (..., F, n) angles (:class:`cortex_ik.hand.Hand`).
"""

from __future__ import annotations

import hashlib
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import pytorch_kinematics as pk
import pytorch_kinematics.transforms as tf
import torch
from pytorch_kinematics.urdf_parser_py.urdf import URDF
from torch import nn

from cortex_ik._validate import as_float_tensor, check_finite, check_last_dim, suggest

__all__ = ["Finger", "RobotModel", "ChainGeometry", "DEFAULT_URDF", "DEFAULT_TIP", "urdf_sha256", "robot_file",
           "VECTOR_MIN_BATCH"]

#: From this many chain postures (batch × chains) on, :meth:`ChainGeometry.tip` rotates vectors instead of
#: forming every joint's rotation matrix (measured: 92 against 154 µs at 18 finger postures, 0.45 against 2.2 ms
#: at 4096).
VECTOR_MIN_BATCH = 256


def robot_file(name: str) -> Path:
    """A robot file shipped with cortex_ik: ``robots/NAME`` of a checkout, or ``cortex_ik/robots/NAME`` of a wheel."""
    here = Path(__file__).resolve().parent
    checkout = here.parent / "robots" / name
    return checkout if checkout.is_file() else here / "robots" / name


#: The Shadow Hand first finger shipped with the repository (``robots/shadow_ff.urdf``).
DEFAULT_URDF = robot_file("shadow_ff.urdf")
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


def _exact_offsets(chain: pk.Chain, robot: URDF) -> None:
    """Re-read every origin and axis in float64.

    pytorch_kinematics parses URDF origins in float32 whatever the chain's dtype (0.033 becomes
    0.032999999821), a 1e-8 m error that ``.to(float64)`` cannot undo. Re-read them from its own URDF
    parser's result and rebuild the chain's caches, so float64 kinematics are exact to rounding.
    """
    stack = [chain._root]
    while stack:
        frame = stack.pop()
        if frame.link is not None and frame.link.name in robot.link_map:
            frame.link.offset = _origin_transform(robot.link_map[frame.link.name].origin)
        if frame.joint is not None and frame.joint.name in robot.joint_map:
            joint = robot.joint_map[frame.joint.name]
            frame.joint.offset = _origin_transform(joint.origin)
            axis = torch.tensor(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), dtype=torch.float64)
            frame.joint.axis = axis / axis.norm()
        stack.extend(frame.children)
    chain.__init__(chain._root, dtype=torch.float64)


def _skew(a: torch.Tensor) -> torch.Tensor:
    """(..., 3) → (..., 3, 3) cross-product matrices [a]×."""
    zero = torch.zeros_like(a[..., 0])
    x, y, z = a.unbind(-1)
    return torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(*a.shape[:-1], 3, 3)


def _check_tree(urdf: Path, root: ET.Element) -> None:
    """Refuse a URDF whose links do not form one tree (a link with two parents, a loop, no single root)."""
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


@dataclass(frozen=True)
class JointInfo:
    """A URDF joint as the kinematics needs it: type, links, limits (rad; None if absent) and mimic tag."""

    name: str
    type: str
    parent: str
    child: str
    lower: float | None
    upper: float | None
    mimic: tuple[str, float, float] | None  # (driver joint, multiplier, offset)

    @property
    def has_limits(self) -> bool:
        return (self.lower is not None and self.upper is not None and math.isfinite(self.lower)
                and math.isfinite(self.upper) and self.lower < self.upper)


class RobotModel:
    """A URDF parsed once: the joint tree, limits, mimic tags, and the pytorch_kinematics chain (float64).

    Args:
        urdf: path of the URDF file. Meshes and other visual or collision data are never loaded: a URDF whose
            mesh files are absent loads fine.

    Attributes:
        path, sha256: the file and the SHA-256 of its bytes.
        root: the root link. joints: name → :class:`JointInfo`. links: every link name, in file order.

    Raises:
        ValueError: a missing or unparseable file, or links that do not form one tree.
    """

    def __init__(self, urdf: str | Path):
        self.path = Path(urdf)
        if not self.path.is_file():
            raise ValueError(f"urdf: no such file {str(self.path)!r}")
        data = self.path.read_bytes()
        try:
            root = ET.fromstring(data)
        except ET.ParseError as exc:
            raise ValueError(f"urdf: {str(self.path)!r} is not a valid URDF (not well-formed XML: {exc})") from exc
        _check_tree(self.path, root)
        try:
            robot = URDF.from_xml_string(data)
            self.chain = pk.build_chain_from_urdf(data)
        except Exception as exc:  # lxml and the URDF parser raise many types; report one
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ValueError(f"urdf: {str(self.path)!r} is not a valid URDF ({first})") from exc
        _exact_offsets(self.chain, robot)
        self.sha256 = hashlib.sha256(data).hexdigest()
        self.links = [link.name for link in robot.links]
        self.joints: dict[str, JointInfo] = {}
        for j in robot.joints:
            lim = getattr(j, "limit", None)
            mimic = None
            if getattr(j, "mimic", None) is not None:
                m = j.mimic
                mimic = (m.joint, 1.0 if m.multiplier is None else float(m.multiplier),
                         0.0 if m.offset is None else float(m.offset))
            self.joints[j.name] = JointInfo(
                j.name, j.type, j.parent, j.child,
                None if lim is None or lim.lower is None else float(lim.lower),
                None if lim is None or lim.upper is None else float(lim.upper), mimic)
        self._parent_joint = {j.child: j.name for j in self.joints.values()}  # child link → joint
        self.root = next(link for link in self.links if link not in self._parent_joint)

    # ---------------------------------------------------------------------------------------------- tree
    def check_link(self, name: str, what: str = "tip") -> None:
        """Raise ``ValueError`` (with close names) if ``name`` is not a link of the URDF."""
        if name not in self.links:
            raise ValueError(f"{what}: link {name!r} is not in {self.path.name} "
                             f"({suggest(name, self.links, what='links')})")

    def ancestors(self, link: str) -> list[str]:
        """The links from ``link`` up to the root, ``link`` first."""
        out = [link]
        while out[-1] in self._parent_joint:
            out.append(self.joints[self._parent_joint[out[-1]]].parent)
        return out

    def common_ancestor(self, links: list[str]) -> str:
        """The deepest link that is an ancestor (or self) of every link in ``links``."""
        common = self.ancestors(links[0])
        for link in links[1:]:
            up = set(self.ancestors(link))
            common = [a for a in common if a in up]
        return common[0]

    def path_joints(self, base: str, tip: str) -> list[str]:
        """Joint names from ``base`` down to ``tip``, in chain order (fixed joints included).

        Raises:
            ValueError: ``base`` is not an ancestor of ``tip``.
        """
        up = self.ancestors(tip)
        if base not in up:
            raise ValueError(f"base: link {base!r} is not above tip {tip!r} in {self.path.name} "
                             f"(its ancestors: {', '.join(up[1:]) or 'none'})")
        return [self._parent_joint[link] for link in reversed(up[: up.index(base)])]

    def driver(self, joint: str) -> tuple[str, float, float]:
        """(driver, multiplier, offset) with ``q_joint = multiplier · q_driver + offset``, mimic chains followed.

        Raises:
            ValueError: a mimic of a missing joint, or a mimic cycle.
        """
        name, a, b, seen = joint, 1.0, 0.0, [joint]
        while self.joints[name].mimic is not None:
            target, mult, off = self.joints[name].mimic
            if target not in self.joints:
                raise ValueError(f"urdf: joint {name!r} mimics {target!r}, which is not a joint of {self.path.name}")
            a, b = a * mult, a * off + b
            if target in seen:
                raise ValueError(f"urdf: mimic cycle through joints {' -> '.join(seen + [target])} in "
                                 f"{self.path.name}")
            seen.append(target)
            name = target
        return name, a, b

    def driver_limits(self, driver: str) -> tuple[float, float]:
        """The driver's range narrowed to what every joint mimicking it allows, rad.

        Raises:
            ValueError: the driver has no finite limits, or its mimics leave it no range.
        """
        info = self.joints[driver]
        if not info.has_limits:
            raise ValueError(f"urdf: joint {driver!r} has no finite lower < upper limits, "
                             f"got {(info.lower, info.upper)}")
        lo, hi = info.lower, info.upper
        for other in self.joints.values():
            if other.mimic is None or not other.has_limits:
                continue
            d, a, b = self.driver(other.name)
            if d != driver or a == 0.0:
                continue
            m_lo, m_hi = sorted(((other.lower - b) / a, (other.upper - b) / a))
            lo, hi = max(lo, m_lo), min(hi, m_hi)
        if not lo < hi:
            raise ValueError(f"urdf: the mimic joints of {driver!r} leave it no range of motion "
                             f"(narrowed to [{lo:g}, {hi:g}] rad)")
        return lo, hi

    # ------------------------------------------------------------------------------------ pk internals
    def serial_chain(self, base: str, tip: str) -> pk.SerialChain:
        """pytorch_kinematics' serial chain from ``base`` to ``tip`` (float64; the reference FK)."""
        root = "" if base == self.root else base
        return pk.SerialChain(self.chain, tip, root_frame_name=root, dtype=torch.float64)


def _merged_geometry(chain: pk.SerialChain) -> tuple[torch.Tensor, torch.Tensor, list[str]]:
    """The chain's fixed frames merged into one static offset per movable joint, and the tip's.

    Returns:
        ``offsets`` (P, 4, 4), P = n_path + 1: offset p < n_path maps joint p's frame (before its rotation) from
        the previous joint's rotated frame (or the base); offset n_path maps the tip from the last joint's;
        ``axes`` (n_path, 3) unit axes in the joints' own frames; the movable joint names in chain order.
    """
    eye = torch.eye(4, dtype=torch.float64)
    acc, offsets, axes, names = eye, [], [], []
    for frame in chain._serial_frames[1:]:  # frame 0 is the base: pk resets its offset to the identity
        off = chain._static_offsets[chain.frame_to_idx[frame.name]].detach().to(torch.float64).cpu()
        acc = acc @ off
        if frame.joint.joint_type != "fixed":
            offsets.append(acc)
            axes.append(frame.joint.axis.detach().to(torch.float64).cpu())
            names.append(frame.joint.name)
            acc = eye
    offsets.append(acc)
    axes_t = torch.stack(axes) if axes else torch.zeros(0, 3, dtype=torch.float64)
    return torch.stack(offsets), axes_t, names


class ChainGeometry(nn.Module):
    """Static geometry of F (padded) serial chains, and their product-of-exponentials kinematics.

    Buffers (not persistent: the URDF defines them), finger-major: ``rot`` (F, P, 3, 3) and ``pos`` (F, P, 3) the
    merged offsets (P = n_path + 1, the last is the tip's), ``axis`` (F, n_path, 3), ``skew`` and ``skew2``
    (F, n_path, 3, 3) = K = [a]× and K², and, when some joint is a mimic, ``mimic_map_t`` (F, n, n_path) and
    ``mimic_offset`` (F, 1, n_path). A padded joint has the identity offset and a zero axis, so it moves nothing.
    A single finger is F = 1.

    Every joint's rotation exp(q K) = I + sin q K + (1 − cos q) K² (Rodrigues) is formed at once, (F, N, n, 3, 3);
    what remains sequential along the chain is one small matrix product per joint.
    """

    def __init__(self, offsets: torch.Tensor, axes: torch.Tensor, mimic_map: torch.Tensor | None,
                 mimic_offset: torch.Tensor | None, *, device=None, dtype=None):
        super().__init__()
        dtype = dtype or torch.get_default_dtype()
        f = {"device": device, "dtype": dtype}
        if offsets.ndim == 3:  # one chain: (P, 4, 4) → (P, 1, 4, 4)
            offsets, axes = offsets[:, None], axes[:, None]
            mimic_map = None if mimic_map is None else mimic_map[None]
            mimic_offset = None if mimic_offset is None else mimic_offset[None]
        offsets, axes = offsets.transpose(0, 1), axes.transpose(0, 1)  # finger-major
        skew = _skew(axes)
        self.register_buffer("rot", offsets[..., :3, :3].to(**f), persistent=False)
        self.register_buffer("pos", offsets[..., :3, 3].to(**f), persistent=False)
        self.register_buffer("axis", axes.to(**f), persistent=False)
        self.register_buffer("skew", skew.to(**f), persistent=False)
        self.register_buffer("skew2", (skew @ skew).to(**f), persistent=False)
        eye = torch.eye(3, dtype=offsets.dtype)
        #: False where every chain's joint offsets (before the tip) are pure translations: no rotation to apply
        self.rotates = not bool(torch.equal(offsets[:, :-1, :3, :3], eye.expand_as(offsets[:, :-1, :3, :3])))
        self.n_chains, self.n_path = offsets.shape[0], axes.shape[1]
        if mimic_map is not None:
            self.register_buffer("mimic_map_t", mimic_map.transpose(-1, -2).to(**f), persistent=False)
            self.register_buffer("mimic_offset", mimic_offset[:, None, :].to(**f), persistent=False)
        else:
            self.mimic_map_t = self.mimic_offset = None

    def repeated(self, copies: int) -> ChainGeometry:
        """These F chains ``copies`` times over, (copies·F) chains finger-major (copy c's chain i is c·F + i), with
        the offsets as they are now."""
        out = ChainGeometry.__new__(ChainGeometry)
        nn.Module.__init__(out)
        for name, buf in self._buffers.items():
            out.register_buffer(name, None if buf is None else buf.repeat(copies, *[1] * (buf.ndim - 1)),
                                persistent=False)
        if self.mimic_map_t is None:
            out.mimic_map_t = out.mimic_offset = None
        out.rotates, out.n_chains, out.n_path = self.rotates, self.n_chains * copies, self.n_path
        return out

    def curvature(self) -> torch.Tensor:
        """(F, n) weights w of each chain's bound on its second-order term: for every posture q and move d of the
        actuated angles, ‖p(q + d) − p(q) − J(q) d‖ ≤ ½ (Σₐ wₐ |dₐ|)², metres (w in √m/rad).

        A revolute chain's second derivatives ∂²p/∂θᵢ∂θⱼ = ωᵢ × (ωⱼ × (p − oⱼ)) (i ≤ j) are at most rⱼ long, rⱼ
        the length of the chain beyond joint j (the sum of its offsets' lengths), and r_max(i,j) ≤ √(rᵢ rⱼ), so
        Taylor's remainder is at most ½ (Σⱼ √rⱼ |Δθⱼ|)²; through a mimic map Δθ = M d, wₐ = Σⱼ |Mⱼₐ| √rⱼ. Read
        from the current offsets (Tool and Growth edit them in place). A padded joint's weight is 0.
        """
        def build():
            link = self.pos[:, 1:].norm(dim=-1)  # (F, n_path): the offset after each path joint, the tip's last
            beyond = link.flip(-1).cumsum(-1).flip(-1)  # (F, n_path) r_j
            weight = beyond.sqrt() * (self.axis.norm(dim=-1) > 0)  # padded joints have a zero axis
            if self.mimic_map_t is not None:
                weight = (self.mimic_map_t.abs() * weight[:, None, :]).sum(-1)  # (F, n)
            return weight

        return self._cached("_curvature", (self.pos,), build)

    def _cached(self, name: str, buffers: tuple[torch.Tensor, ...], build):
        """``build()``, kept under attribute ``name`` until one of ``buffers`` changes (version counter, storage,
        device or dtype: a perturbation may edit them in place, ``.to`` replaces them); rebuilt on every call under
        torch.compile or while a buffer requires grad (no host-side cache, no graph kept across calls)."""
        if torch.compiler.is_compiling() or any(b.requires_grad for b in buffers):
            return build()
        key = tuple((b._version, b.data_ptr(), b.device, b.dtype) for b in buffers)
        cached = getattr(self, name, None)
        if cached is None or cached[0] != key:
            cached = (key, build())
            setattr(self, name, cached)
        return cached[1]

    def _path_angles(self, q: torch.Tensor) -> torch.Tensor:
        """(F, N, n) actuated → (F, N, n_path) path angles: q_path = M q + b (the identity without mimics)."""
        if self.mimic_map_t is None:
            return q
        return q @ self.mimic_map_t + self.mimic_offset

    def path_angles(self, q: torch.Tensor) -> torch.Tensor:
        """(N, F, n) actuated angles → (N, F, n_path) angles of every movable path joint."""
        return self._path_angles(q.transpose(0, 1)).transpose(0, 1)

    def _folded(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """R_j, R_j K_j and R_j K_j², each (n_path, F, 1, 3, 3), joint-major: R_j exp(q K_j) = R_j + sin q (R_j K_j)
        + (1 − cos q)(R_j K_j²) (:meth:`_cached`)."""
        def build():
            r = self.rot[:, :-1].transpose(0, 1)[:, :, None]  # (n_path, F, 1, 3, 3)
            if not self.rotates:  # pure translations, as every other path reads them
                r = torch.eye(3, dtype=r.dtype, device=r.device).expand_as(r)
            k, k2 = self.skew.transpose(0, 1)[:, :, None], self.skew2.transpose(0, 1)[:, :, None]
            return r.contiguous(), (r @ k).contiguous(), (r @ k2).contiguous()

        return self._cached("_folded_cache", (self.rot, self.skew), build)

    def tip(self, q: torch.Tensor) -> torch.Tensor:
        """Tip positions (N, F, 3) of actuated angles (N, F, n).

        p = T_0(q_0) ⋯ T_{n−1}(q_{n−1}) · t_tip with T_j = (R_j exp(q_j [a_j]×), t_j), evaluated from the tip back
        to the base, so only a vector is carried along the chain: v ← M_j v + t_j. Small batches form every
        M_j = R_j + sin q_j (R_j K_j) + (1 − cos q_j)(R_j K_j²) at once, joint-major, so each step along the chain
        is one batched product (a loop of small tensors costs its kernel launches); from :data:`VECTOR_MIN_BATCH`
        postures on the vector is rotated by Rodrigues' formula directly, v ← v + sin q K v + (1 − cos q) K² v,
        never forming a matrix (7× less memory traffic at 4096 hand postures). The branch depends on shapes only.
        """
        n_b, n_f, n_p = q.shape[0], self.n_chains, self.n_path
        if n_b * n_f >= VECTOR_MIN_BATCH:
            return self._tip_rodrigues(q)
        r, rk, rk2 = self._folded()
        ang = self._path_angles(q.transpose(0, 1)).permute(2, 0, 1).contiguous()[..., None, None]  # (n_path, F, N, ..)
        m = torch.addcmul(torch.addcmul(r, torch.sin(ang), rk), 1.0 - torch.cos(ang), rk2)  # (n_path, F, N, 3, 3)
        m = m.reshape(n_p, n_f * n_b, 3, 3)
        shift = self.pos.transpose(0, 1)[:, :, None, :, None].expand(n_p + 1, n_f, n_b, 3, 1)
        shift = shift.reshape(n_p + 1, n_f * n_b, 3, 1)  # t_j for every chain posture, (n_path + 1, F·N, 3, 1)
        v = shift[n_p]  # the tip in the last joint's frame
        for j in range(n_p - 1, -1, -1):
            v = torch.baddbmm(shift[j], m[j], v)
        return v.reshape(n_f, n_b, 3).transpose(0, 1)

    def _tip_rodrigues(self, q: torch.Tensor) -> torch.Tensor:
        """:meth:`tip` by rotating one vector per chain and posture, (N, F, n) → (N, F, 3)."""
        qp = self._path_angles(q.transpose(0, 1))  # (F, N, n_path)
        s, c = torch.sin(qp), 1.0 - torch.cos(qp)
        v = self.pos[:, None, -1].expand(self.n_chains, qp.shape[1], 3)  # (F, N, 3), row vectors
        for j in range(self.n_path - 1, -1, -1):
            kt = self.skew[:, j].transpose(-1, -2)  # (F, 3, 3): v Kᵀ = (K v)ᵀ
            kv = v @ kt
            v = v + s[..., j, None] * kv + c[..., j, None] * (kv @ kt)
            if self.rotates:
                v = v @ self.rot[:, j].transpose(-1, -2)
            v = v + self.pos[:, None, j]
        return v.transpose(0, 1)

    def _joint_major(self) -> tuple[torch.Tensor, ...]:
        """K_j, K_j², R_{j+1}, t_{j+1} and a_j, joint-major ((n_path, F, 1, ·) each), for :meth:`tip_and_jacobian`'s
        batched products (:meth:`_cached`)."""
        def build():
            k, k2 = self.skew.transpose(0, 1)[:, :, None], self.skew2.transpose(0, 1)[:, :, None]
            r_next = self.rot[:, 1:].transpose(0, 1)[:, :, None]  # (n_path, F, 1, 3, 3)
            t_next = self.pos[:, 1:].transpose(0, 1)[:, :, None, :, None]  # (n_path, F, 1, 3, 1)
            axis = self.axis.transpose(0, 1)[:, :, None, :, None]  # (n_path, F, 1, 3, 1)
            return tuple(t.contiguous() for t in (k, k2, r_next, t_next, axis))

        return self._cached("_joint_major_cache", (self.rot, self.pos, self.skew, self.axis), build)

    def tip_and_jacobian(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Tips (N, F, 3) and positional Jacobians (N, F, 3, n) w.r.t. the actuated angles, base to tip.

        The world frame before joint j, (W_j, o_j), is accumulated along the chain, W_{j+1} = W_j M_j R_{j+1},
        o_{j+1} = o_j + W_j M_j t_{j+1} (with M_j = exp(q_j K_j), W_0 = R_0, o_0 = t_0); column j of the path
        Jacobian is ω_j × (p_tip − o_j) with ω_j = W_j a_j, and mimic columns fold into their drivers'. Every
        M_j R_{j+1} and M_j t_{j+1} is formed at once, joint-major, so each step along the chain is two batched
        products (a loop of small tensors costs its kernel launches).
        """
        n_b, n_f, n_p = q.shape[0], self.n_chains, self.n_path
        k, k2, r_next, t_next, axis = self._joint_major()
        ang = self._path_angles(q.transpose(0, 1)).permute(2, 0, 1).contiguous()[..., None, None]  # (n_path, F, N, ..)
        eye = torch.eye(3, dtype=ang.dtype, device=ang.device)
        mq = torch.addcmul(torch.addcmul(eye, torch.sin(ang), k), 1.0 - torch.cos(ang), k2)  # (n_path, F, N, 3, 3)
        step = (mq @ r_next if self.rotates else mq).reshape(n_p, n_f * n_b, 3, 3)  # exp(q_j K_j) R_{j+1}
        shift = (mq @ t_next).reshape(n_p, n_f * n_b, 3, 1)  # exp(q_j K_j) t_{j+1}
        frame = self.rot[:, None, 0].expand(n_f, n_b, 3, 3).reshape(n_f * n_b, 3, 3)  # W_0
        origin = self.pos[:, None, 0, :, None].expand(n_f, n_b, 3, 1).reshape(n_f * n_b, 3, 1)  # o_0
        frames, origins = [], []
        for j in range(n_p):
            frames.append(frame)
            origins.append(origin)
            origin = torch.baddbmm(origin, frame, shift[j])
            if j + 1 < n_p:
                frame = torch.bmm(frame, step[j])
        tip = origin.reshape(n_f, n_b, 3)
        omega = (torch.stack(frames).reshape(n_p, n_f, n_b, 3, 3) @ axis)[..., 0]  # (n_path, F, N, 3)
        arm = tip - torch.stack(origins).reshape(n_p, n_f, n_b, 3)  # (n_path, F, N, 3)
        jac = torch.linalg.cross(omega, arm, dim=-1).permute(1, 2, 3, 0)  # (F, N, 3, n_path)
        if self.mimic_map_t is not None:
            jac = jac @ self.mimic_map_t[:, None].transpose(-1, -2)
        return tip.transpose(0, 1), jac.transpose(0, 1)


class Finger(nn.Module):
    """A serial revolute chain's tip position and positional Jacobian, in its base link's frame.

    Args:
        urdf: path of the URDF file (default: ``robots/shadow_ff.urdf``).
        tip: name of the end link whose origin is the fingertip (default ``rh_fftip``).
        base: the link whose frame positions are expressed in (default: the URDF's root link).
        fast: evaluate FK and the Jacobian with the closed-form product of exponentials (default) rather
            than pytorch_kinematics' general tree code (the reference; same numbers to 1e-12 in float64).
        model: an already parsed :class:`RobotModel` of ``urdf`` (a hand parses its URDF once for every finger).
        device, dtype: factory arguments, as for ``nn.Linear`` (default dtype: torch's default).

    Attributes:
        joint_names: the actuated joints from the base to the tip, in chain order (mimic joints excluded; a
            mimic's driver appears where its first follower does).
        path_joint_names: every movable joint on the path, mimics included.
        lower, upper: (n,) actuated joint limits in radians (buffers), narrowed by the mimics' limits.
        urdf_path, urdf_hash: the file and the SHA-256 of its bytes.

    The output dtype and device follow the module's (set them with ``.to``); inputs are cast to it.

    Raises:
        ValueError: a missing or malformed URDF, an unknown tip or base, a path joint that is not revolute with
            finite limits (or fixed), a bad mimic tag, or no actuated joint between the base and the tip.
    """

    def __init__(self, urdf: str | Path = DEFAULT_URDF, tip: str = DEFAULT_TIP, *, base: str | None = None,
                 fast: bool = True, model: RobotModel | None = None, device=None, dtype=None):
        super().__init__()
        model = model if model is not None else RobotModel(urdf)
        self.urdf_path = model.path
        self.urdf_hash = model.sha256
        if not isinstance(tip, str) or not tip:
            raise ValueError(f"tip: expected a link name, got {tip!r}")
        model.check_link(tip, "tip")
        base = model.root if base is None else base
        model.check_link(base, "base")
        self.tip, self.base = tip, base
        path = model.path_joints(base, tip)
        movable = []
        for name in path:
            info = model.joints[name]
            if info.type == "fixed":
                continue
            if info.type not in ("revolute", "continuous"):
                raise ValueError(f"urdf: joint {name!r} is {info.type}; the chain to {tip!r} must be revolute "
                                 "joints (with limits) and fixed joints only")
            if info.mimic is None and not info.has_limits:
                raise ValueError(f"urdf: joint {name!r} has no finite lower < upper limits, "
                                 f"got {(info.lower, info.upper)}")
            movable.append(name)
        if not movable:
            raise ValueError(f"tip: the chain from {base!r} to {tip!r} has no movable joint")
        drivers = [model.driver(name) for name in movable]  # (driver, a, b) per path joint
        self.joint_names: list[str] = list(dict.fromkeys(d for d, _, _ in drivers))
        self.path_joint_names: list[str] = movable
        for d in self.joint_names:
            if model.joints[d].type not in ("revolute", "continuous"):
                raise ValueError(f"urdf: joint {d!r}, which {tip!r}'s chain follows through a mimic, is "
                                 f"{model.joints[d].type}; expected revolute")
        limits = [model.driver_limits(d) for d in self.joint_names]
        dtype = dtype or torch.get_default_dtype()
        chain = model.serial_chain(base, tip)
        offsets, axes, names = _merged_geometry(chain)  # from the float64 chain, before any cast
        if names != movable:  # pk and the URDF disagree on the chain: a parser change, not a user error
            raise RuntimeError(f"pytorch_kinematics chain joints {names} differ from the URDF's {movable}")
        self._mimic = any(d != name or a != 1.0 or b != 0.0 for name, (d, a, b) in zip(movable, drivers, strict=True))
        mimic_map = mimic_offset = None
        if self._mimic:
            mimic_map = torch.zeros(len(movable), len(self.joint_names), dtype=torch.float64)
            mimic_offset = torch.zeros(len(movable), dtype=torch.float64)
            for p, (d, a, b) in enumerate(drivers):
                mimic_map[p, self.joint_names.index(d)] = a
                mimic_offset[p] = b
        #: float64 CPU copies of the geometry, which a hand stacks with its other fingers'
        self.source_geometry = (offsets, axes, mimic_map, mimic_offset)
        self._chain = chain.to(dtype=dtype, device=device)
        self.geometry = ChainGeometry(offsets, axes, mimic_map, mimic_offset, device=device, dtype=dtype)
        self.register_buffer("lower", torch.tensor([lo for lo, _ in limits], dtype=dtype, device=device))
        self.register_buffer("upper", torch.tensor([hi for _, hi in limits], dtype=dtype, device=device))
        self.fast = bool(fast)

    @property
    def n_joints(self) -> int:
        """Number of actuated joints n."""
        return len(self.joint_names)

    @property
    def chain_shape(self) -> tuple[int, ...]:
        """The leading shape of one posture beyond its joint axis: () for a finger ((F,) for a hand)."""
        return ()

    @property
    def width(self) -> int:
        """Size of the joint axis of a posture: n."""
        return self.n_joints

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

    def _reference(self, flat: torch.Tensor, *, jacobian: bool):
        """pytorch_kinematics' FK (and Jacobian) of the path angles; mimic columns folded into the drivers'."""
        qp = self.geometry.path_angles(flat[:, None, :])[:, 0]
        if not jacobian:
            return self._chain.forward_kinematics(qp).get_matrix()[:, :3, 3], None
        jac, mat = self._chain.jacobian(qp, ret_eef_pose=True)
        jac = jac[:, :3, :]
        if self.geometry.mimic_map_t is not None:
            jac = jac @ self.geometry.mimic_map_t[0].transpose(-1, -2)
        return mat[:, :3, 3], jac

    def fk(self, q) -> torch.Tensor:
        """Fingertip position.

        Args:
            q: (..., n) actuated joint angles, rad.

        Returns:
            (..., 3) fingertip position in the base frame, metres.
        """
        flat, batch = self._prepare(q)
        pos = self._fk(flat) if self.fast else self._reference(flat, jacobian=False)[0]
        return pos.reshape(*batch, 3)

    def jacobian(self, q) -> torch.Tensor:
        """Positional Jacobian d(tip)/dq.

        Args:
            q: (..., n) actuated joint angles, rad.

        Returns:
            (..., 3, n) in metres per radian, base frame.
        """
        return self.fk_and_jacobian(q)[1]

    def fk_and_jacobian(self, q) -> tuple[torch.Tensor, torch.Tensor]:
        """Fingertip position (..., 3), metres, and Jacobian (..., 3, n), m/rad, in one pass."""
        flat, batch = self._prepare(q)
        pos, jac = self._fk_and_jacobian(flat) if self.fast else self._reference(flat, jacobian=True)
        return pos.reshape(*batch, 3), jac.reshape(*batch, 3, self.n_joints)

    # The loops' unchecked forms: (B, n) angles of the module's dtype and device, checked once at the loop's entry.
    def _fk(self, q: torch.Tensor) -> torch.Tensor:
        return self.geometry.tip(q[:, None, :])[:, 0] if self.fast else self._reference(q, jacobian=False)[0]

    def _fk_and_jacobian(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if not self.fast:
            return self._reference(q, jacobian=True)
        pos, jac = self.geometry.tip_and_jacobian(q[:, None, :])
        return pos[:, 0], jac[:, 0]

    def _jacobian(self, q: torch.Tensor) -> torch.Tensor:
        return self._fk_and_jacobian(q)[1]

    def clamp(self, q: torch.Tensor) -> torch.Tensor:
        """Clamp (..., n) joint angles to the limits."""
        return torch.maximum(torch.minimum(q, self.upper), self.lower)

    def path_angles(self, q: torch.Tensor) -> torch.Tensor:
        """(..., n) actuated angles → (..., n_path) angles of every movable path joint (mimics included)."""
        flat, batch = self._prepare(q)
        return self.geometry.path_angles(flat[:, None, :])[:, 0].reshape(*batch, len(self.path_joint_names))

    def frame_points(self, q) -> torch.Tensor:
        """(L, 3) origins of every frame from the base to the tip at one posture ``q`` (n,), metres (stick figures)."""
        qp = self.path_angles(torch.as_tensor(q, dtype=self.lower.dtype, device=self.lower.device).reshape(1, -1))
        frames = self._chain.forward_kinematics(qp, end_only=False)
        names = self._chain.get_frame_names(exclude_fixed=False)
        return torch.stack([frames[name].get_matrix()[0, :3, 3] for name in names])

    def extra_repr(self) -> str:
        return (f"urdf={self.urdf_path.name!r}, base={self.base!r}, tip={self.tip!r}, joints={self.joint_names}, "
                f"fast={self.fast}")
