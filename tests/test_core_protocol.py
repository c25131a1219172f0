"""The centre-out protocol against DESIGN.md's table."""

from __future__ import annotations

import torch

from cortex_ik import protocol

DESIGN_TABLE = [  # x, y, z in metres, DESIGN.md
    (0.033, -0.04191, 0.14335), (0.033, -0.04630, 0.15396), (0.033, -0.05691, 0.15835),
    (0.033, -0.06752, 0.15396), (0.033, -0.07191, 0.14335), (0.033, -0.06752, 0.13275),
    (0.033, -0.05691, 0.12835), (0.033, -0.04630, 0.13275),
    (0.023, -0.05691, 0.14335), (0.023, -0.04691, 0.14335), (0.023, -0.05691, 0.15335),
    (0.023, -0.06691, 0.14335), (0.023, -0.05691, 0.13335),
    (0.043, -0.05691, 0.14335), (0.043, -0.04691, 0.14335), (0.043, -0.05691, 0.15335),
    (0.043, -0.06691, 0.14335), (0.043, -0.05691, 0.13335),
]


def test_targets_match_design_table(finger64):
    t = protocol.targets(finger64.fk(protocol.start_posture()))
    assert t.shape == (18, 3)
    torch.testing.assert_close(t, torch.tensor(DESIGN_TABLE, dtype=torch.float64), atol=6e-6, rtol=0)


def test_planes_and_geometry(finger64):
    p0 = finger64.fk(protocol.start_posture())
    t = protocol.targets(p0)
    planes = protocol.target_planes()
    assert planes.count("middle") == 8 and planes.count("back") == 5 and planes.count("front") == 5
    middle = t[[i for i, p in enumerate(planes) if p == "middle"]]
    torch.testing.assert_close((middle - p0).norm(dim=-1), torch.full((8,), 0.015, dtype=torch.float64))
    for plane, dx in (("back", -0.010), ("front", 0.010)):
        pts = t[[i for i, p in enumerate(planes) if p == plane]]
        torch.testing.assert_close(pts[:, 0], torch.full((5,), float(p0[0]) + dx, dtype=torch.float64))


def test_start_posture_degrees():
    torch.testing.assert_close(protocol.start_posture().rad2deg(), torch.tensor([0.0, 10.0, 60.0, 30.0],
                                                                                  dtype=torch.float64))
