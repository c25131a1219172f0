"""A hand: every fingertip of a URDF tree, from one parse, evaluated together.

:class:`Hand` takes a URDF and the names of its tip links. The *base* link is the deepest common ancestor of the
tips (the root for a single tip) unless one is named; tips and targets are in its frame, and joints above it
keep their start value (they do not move a position expressed in the base's own frame). Each tip gets a
:class:`~cortex_ik.kinematics.Finger`, the serial chain from the base to it, built from the same
:class:`~cortex_ik.kinematics.RobotModel`; joints on no base → tip path are ignored. Mimic joints follow their
driver and are never commanded. Two fingers may not share an actuated joint below the base.

Layout. A hand posture is a padded (..., F, W) tensor: one row per finger (in ``tips`` order), W = the largest
finger's joint count; a finger with fewer joints leaves its last slots at 0, where ``lower = upper = 0`` keeps
them (``joint_mask`` marks the real slots). :meth:`pack` and :meth:`unpack` convert to and from the flat (..., n)
vector of every actuated joint in :attr:`joint_names` order (fingers in tip order, each in chain order). The
fingers' geometry is stacked along the finger axis, so one call of the product-of-exponentials kinematics
(:class:`~cortex_ik.kinematics.ChainGeometry`) evaluates every finger: a hand costs little more than a finger.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from cortex_ik._validate import as_float_tensor, check_finite, check_int
from cortex_ik.kinematics import ChainGeometry, Finger, RobotModel, robot_file

__all__ = ["Hand", "SHADOW_HAND_URDF", "SHADOW_TIPS", "default_tips"]

#: The Shadow right hand shipped with the repository (``robots/shadow_hand.urdf``).
SHADOW_HAND_URDF = robot_file("shadow_hand.urdf")
#: Its five fingertip links, the default tips of any URDF that has them.
SHADOW_TIPS = ("rh_fftip", "rh_mftip", "rh_rftip", "rh_lftip", "rh_thtip")


def default_tips(model: RobotModel) -> list[str]:
    """The Shadow fingertips that ``model`` has, in :data:`SHADOW_TIPS` order.

    Raises:
        ValueError: it has none (then the tips must be named).
    """
    tips = [t for t in SHADOW_TIPS if t in model.links]
    if not tips:
        leaves = [link for link in model.links if all(j.parent != link for j in model.joints.values())]
        raise ValueError(f"tip: {model.path.name} has none of the Shadow fingertips; name its tip links "
                         f"(leaf links: {', '.join(leaves[:12])}{', ...' if len(leaves) > 12 else ''})")
    return tips


class Hand(nn.Module):
    """Several fingertips of one URDF tree (see the module docstring).

    Args:
        urdf: the URDF file (default ``robots/shadow_hand.urdf``).
        tips: tip link names (default: the Shadow fingertips the file has, :func:`default_tips`).
        base: the link whose frame everything is expressed in (default: the deepest common ancestor of the
            tips; the root link for a single tip).
        model: an already parsed :class:`~cortex_ik.kinematics.RobotModel` of ``urdf``.
        device, dtype: factory arguments.

    Attributes:
        fingers: one :class:`~cortex_ik.kinematics.Finger` per tip (``nn.ModuleList``).
        tips, base: link names. joint_names: every actuated joint, fingers in tip order.
        lower, upper: (F, W) padded limits, rad (buffers). joint_mask: (F, W) bool, True on real slots.
        finger_of_joint: (n,) the finger of each actuated joint.

    Raises:
        ValueError: an unknown or duplicated tip, a base that is not above every tip, two tips whose chains share
            an actuated joint, or any error of :class:`~cortex_ik.kinematics.Finger`.
    """

    def __init__(self, urdf: str | Path = SHADOW_HAND_URDF, tips=None, *, base: str | None = None,
                 model: RobotModel | None = None, device=None, dtype=None):
        super().__init__()
        model = model if model is not None else RobotModel(urdf)
        if tips is None:
            tips = default_tips(model)
        if isinstance(tips, str):
            tips = [t.strip() for t in tips.split(",")]
        tips = list(tips)
        if not tips or not all(isinstance(t, str) and t for t in tips):
            raise ValueError(f"tips: expected one or more link names, got {tips!r}")
        twice = sorted({t for t in tips if tips.count(t) > 1})
        if twice:
            raise ValueError(f"tips: {', '.join(twice)} given more than once")
        for t in tips:
            model.check_link(t, "tip")
        if base is None:
            base = model.root if len(tips) == 1 else model.common_ancestor(tips)
            if base in tips:
                raise ValueError(f"tips: {base!r} is above the other tips; a tip must end a finger")
        else:
            model.check_link(base, "base")
        self.model_path, self.urdf_hash = model.path, model.sha256
        self.base = base
        dtype = dtype or torch.get_default_dtype()
        fingers = [Finger(tip=t, base=base, model=model, device=device, dtype=dtype) for t in tips]
        owner: dict[str, str] = {}
        for finger in fingers:
            for name in finger.joint_names:
                if name in owner:
                    raise ValueError(f"tips: {owner[name]!r} and {finger.tip!r} share the actuated joint {name!r} "
                                     f"below the base {base!r}; choose a lower --base or other tips")
                owner[name] = finger.tip
        self._build(fingers, tips, device, dtype)

    def repeated(self, copies: int) -> Hand:
        """This hand's fingers ``copies`` times over along the finger axis (copy c's finger i is finger c·F + i),
        sharing their modules, with this hand's limits and geometry as they are now: one reaching loop then moves
        several networks' hands at once, each copy exactly as the hand alone (the training's batched evaluations,
        :meth:`cortex_ik.training.Evaluator.evaluate_many`). Its ``joint_names`` repeat too: it is a loop's plant,
        not a robot to export."""
        copies = check_int("copies", copies)
        out = Hand.__new__(Hand)
        nn.Module.__init__(out)
        out.model_path, out.urdf_hash, out.base = self.model_path, self.urdf_hash, self.base
        out._build(list(self.fingers) * copies, list(self.tips) * copies, self.lower.device, self.lower.dtype,
                   geometry=self.geometry.repeated(copies))
        out.lower.copy_(self.lower.repeat(copies, 1))  # this hand's own limits and offsets, as they are now
        out.upper.copy_(self.upper.repeat(copies, 1))
        return out

    def _build(self, fingers: list[Finger], tips: list[str], device, dtype, *,
               geometry: ChainGeometry | None = None) -> None:
        """The fingers, the padded limits and masks, and the stacked geometry (the tail of the constructor)."""
        self.tips = tips
        self.fingers = nn.ModuleList(fingers)
        self.joint_names: list[str] = [name for f in self.fingers for name in f.joint_names]
        self.finger_joint_names: list[list[str]] = [list(f.joint_names) for f in self.fingers]
        n_f, width = len(tips), max(f.n_joints for f in self.fingers)
        self._width = width
        lower = torch.zeros(n_f, width, dtype=torch.float64)
        upper = torch.zeros(n_f, width, dtype=torch.float64)
        mask = torch.zeros(n_f, width, dtype=torch.bool)
        for i, f in enumerate(self.fingers):
            lower[i, : f.n_joints] = f.lower.detach().double().cpu()
            upper[i, : f.n_joints] = f.upper.detach().double().cpu()
            mask[i, : f.n_joints] = True
        self.register_buffer("lower", lower.to(dtype=dtype, device=device))
        self.register_buffer("upper", upper.to(dtype=dtype, device=device))
        self.register_buffer("joint_mask", mask.to(device), persistent=False)
        flat = torch.arange(n_f * width).reshape(n_f, width)[mask]  # (n,) slot of each actuated joint
        self.register_buffer("_slots", flat.to(device), persistent=False)
        self.register_buffer("finger_of_joint", torch.nonzero(mask)[:, 0].to(device), persistent=False)
        self.geometry = self._stack_geometry(device, dtype) if geometry is None else geometry

    def _stack_geometry(self, device, dtype) -> ChainGeometry:
        """The fingers' merged offsets stacked along a finger axis, padded with identity joints."""
        n_path = max(f.source_geometry[1].shape[0] for f in self.fingers)
        n_f, width = len(self.fingers), self._width
        offsets = torch.eye(4, dtype=torch.float64).repeat(n_path + 1, n_f, 1, 1)  # (P, F, 4, 4)
        axes = torch.zeros(n_path, n_f, 3, dtype=torch.float64)
        any_mimic = any(f.source_geometry[2] is not None for f in self.fingers)
        mimic_map = torch.zeros(n_f, n_path, width, dtype=torch.float64) if any_mimic else None
        mimic_offset = torch.zeros(n_f, n_path, dtype=torch.float64) if any_mimic else None
        for i, f in enumerate(self.fingers):
            off, ax, m_map, m_off = f.source_geometry
            k = ax.shape[0]
            offsets[:k, i] = off[:k]
            offsets[n_path, i] = off[k]  # the tip's offset stays last
            axes[:k, i] = ax
            if any_mimic:
                mimic_map[i, :k, : f.n_joints] = torch.eye(k, f.n_joints, dtype=torch.float64) if m_map is None \
                    else m_map
                if m_off is not None:
                    mimic_offset[i, :k] = m_off
        return ChainGeometry(offsets, axes, mimic_map, mimic_offset, device=device, dtype=dtype)

    # ------------------------------------------------------------------------------------------ shapes
    @property
    def has_mimics(self) -> bool:
        """Whether some finger's chain has a mimic joint (a path joint that follows its driver)."""
        return any(f.source_geometry[2] is not None for f in self.fingers)

    @property
    def n_fingers(self) -> int:
        """F, the number of tips."""
        return len(self.tips)

    @property
    def n_joints(self) -> int:
        """n, the number of actuated joints of the whole hand."""
        return len(self.joint_names)

    @property
    def chain_shape(self) -> tuple[int, ...]:
        """The leading shape of one posture beyond its joint axis: (F,)."""
        return (self.n_fingers,)

    @property
    def width(self) -> int:
        """W, the joint slots per finger (the largest finger's joint count)."""
        return self._width

    @property
    def urdf_path(self) -> Path:
        return self.model_path

    def pack(self, q: torch.Tensor) -> torch.Tensor:
        """Padded (..., F, W) → flat (..., n) actuated angles in :attr:`joint_names` order."""
        return q.reshape(*q.shape[:-2], self.n_fingers * self.width)[..., self._slots]

    def unpack(self, q: torch.Tensor) -> torch.Tensor:
        """Flat (..., n) actuated angles → padded (..., F, W), zeros in the padding slots."""
        out = q.new_zeros(*q.shape[:-1], self.n_fingers * self.width)
        out = out.index_copy(-1, self._slots, q) if q.ndim == 1 else out.index_copy(q.ndim - 1, self._slots, q)
        return out.reshape(*q.shape[:-1], self.n_fingers, self.width)

    def _prepare(self, q) -> tuple[torch.Tensor, tuple[int, ...]]:
        q = as_float_tensor("q", q)
        f, w = self.n_fingers, self.width
        if q.ndim < 2 or tuple(q.shape[-2:]) != (f, w):
            raise ValueError(f"q: expected shape (..., {f}, {w}) (padded joint angles of fingers "
                             f"{', '.join(self.tips)}, rad), got {tuple(q.shape)}")
        q = q.to(dtype=self.lower.dtype, device=self.lower.device)
        check_finite("q", q)
        batch = q.shape[:-2]
        return q.reshape(-1, f, w), batch

    # ------------------------------------------------------------------------------------- kinematics
    def fk(self, q) -> torch.Tensor:
        """Fingertip positions.

        Args:
            q: (..., F, W) padded joint angles, rad.

        Returns:
            (..., F, 3) fingertip positions in the base frame, metres, in ``tips`` order.
        """
        flat, batch = self._prepare(q)
        return self._fk(flat).reshape(*batch, self.n_fingers, 3)

    def jacobian(self, q) -> torch.Tensor:
        """(..., F, 3, W) each fingertip's positional Jacobian w.r.t. its own finger's slots, m/rad."""
        return self.fk_and_jacobian(q)[1]

    def fk_and_jacobian(self, q) -> tuple[torch.Tensor, torch.Tensor]:
        """Fingertips (..., F, 3), metres, and Jacobians (..., F, 3, W), m/rad, in one pass."""
        flat, batch = self._prepare(q)
        pos, jac = self._fk_and_jacobian(flat)
        return pos.reshape(*batch, self.n_fingers, 3), jac.reshape(*batch, self.n_fingers, 3, self.width)

    # The loops' unchecked forms: (B, F, W) angles of the module's dtype and device, checked once at the loop's entry.
    def _fk(self, q: torch.Tensor) -> torch.Tensor:
        return self.geometry.tip(q)

    def _fk_and_jacobian(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.geometry.tip_and_jacobian(q)

    def _jacobian(self, q: torch.Tensor) -> torch.Tensor:
        return self.geometry.tip_and_jacobian(q)[1]

    def clamp(self, q: torch.Tensor) -> torch.Tensor:
        """Clamp (..., F, W) joint angles to the limits (padding slots to 0)."""
        return torch.maximum(torch.minimum(q, self.upper), self.lower)

    def extra_repr(self) -> str:
        return f"urdf={self.model_path.name!r}, base={self.base!r}, tips={self.tips}, joints={self.n_joints}"
