"""TensorBoard logging of a babbling run: the tags ``train/babble.py`` writes.

Scalars (step = babbling movements so far):
``reach_error_mm/all``, ``/back``, ``/middle``, ``/front`` (closed-loop mean over the plane's targets, every
finger pooled), ``reach_error_mm/<tip>`` (each finger's own mean), ``reach_error_mm/all_sd``,
``reach_error_mm/open_loop``, ``inverse_error/jg_minus_i`` (mean over fingers), ``inverse_error/<tip>``,
``babbling/loss`` (the record's ``loss``: the next babbling minibatch's under the evaluated network,
:class:`~cortex_ik.training.Trainer`); at the end of a run that measures it, the closed loop without vision
(``reach_error_mm/without_vision``: a command plant's G on its position model; ``forward_model/without_vision_mm``:
a URDF run's forward model on itself), G corrected by the forward model (``corrected/reach_error_mm``,
``corrected/open_loop_mm``; :class:`~cortex_ik.controllers.CorrectedController`), a command plant's position
model carried onto the commands (``position/reach_error_mm``, ``position/open_loop_mm``;
:class:`~cortex_ik.plant_reach.PositionController`), ``phase/{early,middle,late}_{mean,sd}_mm``, the hparams
with the final metrics, and the figure ``figures/center_out`` (``figures/hand`` for several fingers).
"""

from __future__ import annotations

import torch
from torch.utils.tensorboard import SummaryWriter

__all__ = ["RunLogger", "SCALAR_TAGS"]

#: Scalar tags logged at every evaluation.
SCALAR_TAGS = (
    "reach_error_mm/all",
    "reach_error_mm/all_sd",
    "reach_error_mm/back",
    "reach_error_mm/middle",
    "reach_error_mm/front",
    "reach_error_mm/open_loop",
    "inverse_error/jg_minus_i",
    "babbling/loss",
)


class RunLogger:
    """A SummaryWriter that knows the protocol's planes and the hand's tips.

    Args:
        logdir: the run folder.
        planes: per finger, the plane label of each of its targets (:attr:`cortex_ik.training.Evaluator.planes`).
        tips: the fingers' tip links, in the records' finger order.
        purge_step: drop events at or after this step (a resumed run).
    """

    def __init__(self, logdir, planes: list[list[str]], tips: list[str], *, purge_step: int | None = None):
        self.writer = SummaryWriter(log_dir=str(logdir), purge_step=purge_step)
        self.planes = planes
        self.tips = list(tips)

    def log_eval(self, rec: dict) -> None:
        """Log one evaluation record of :class:`~cortex_ik.training.Trainer` (errors (T, F))."""
        step, err = rec["movements"], rec["reach_error_mm"]
        w = self.writer
        w.add_scalar("reach_error_mm/all", float(err.mean()), step)
        w.add_scalar("reach_error_mm/all_sd", float(err.std(unbiased=False)), step)
        for plane in ("back", "middle", "front"):
            vals = [err[t, f] for f, labels in enumerate(self.planes) for t, p in enumerate(labels) if p == plane]
            if vals:
                w.add_scalar(f"reach_error_mm/{plane}", float(torch.stack(vals).mean()), step)
        for f, tip in enumerate(self.tips):
            w.add_scalar(f"reach_error_mm/{tip}", float(err[:, f].mean()), step)
            w.add_scalar(f"inverse_error/{tip}", float(rec["inverse_error_fingers"][f]), step)
        w.add_scalar("reach_error_mm/open_loop", float(rec["open_loop_error_mm"].mean()), step)
        w.add_scalar("inverse_error/jg_minus_i", rec["inverse_error"], step)
        for key, tag in (("blind_error_mm", "reach_error_mm/without_vision"),
                         ("forward_blind_error_mm", "forward_model/without_vision_mm"),
                         ("corrected_reach_error_mm", "corrected/reach_error_mm"),
                         ("corrected_open_loop_error_mm", "corrected/open_loop_mm"),
                         ("position_reach_error_mm", "position/reach_error_mm"),
                         ("position_open_loop_error_mm", "position/open_loop_mm")):
            if key in rec:  # measured once, at the end of the run
                w.add_scalar(tag, float(rec[key].mean()), step)
        if rec["loss"] == rec["loss"]:  # NaN at a command plant's start (no movement yet)
            w.add_scalar("babbling/loss", rec["loss"], step)

    def log_summary(self, summary: dict, step: int, hparams: dict) -> None:
        """Phase table as scalars, and the hparams with the final metrics."""
        w = self.writer
        for phase, row in summary["phases"].items():
            w.add_scalar(f"phase/{phase}_mean_mm", row["mean_mm"], step)
            w.add_scalar(f"phase/{phase}_sd_mm", row["sd_mm"], step)
        final = summary["final"]
        metrics = {
            "hparam/late_mean_mm": summary["phases"]["late"]["mean_mm"],
            "hparam/final_reach_error_mm": final["reach_error_mm_mean"],
            "hparam/final_open_loop_error_mm": final["open_loop_error_mm_mean"],
            "hparam/final_inverse_error": final["inverse_error"],
        }
        clean = {k: (v if isinstance(v, (int, float, str, bool)) else str(v)) for k, v in hparams.items()}
        w.add_hparams(clean, metrics, run_name=".")

    def log_figure(self, tag: str, fig, step: int) -> None:
        self.writer.add_figure(tag, fig, step, close=False)

    def close(self) -> None:
        self.writer.flush()
        self.writer.close()
