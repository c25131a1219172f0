"""Command plants on the command line (DESIGN.md, "Plants"): ``train/babble.py --plant/--mjcf`` and ``eval/reach.py``
on their checkpoints, the ``--trace`` replayed with MuJoCo alone, the baselines, and every bad input of issue 12.

The training round trips and the trace run the scripts as a user would (subprocesses); the controllers and the bad
inputs call the scripts' ``cli(argv)`` in-process (the same code path, minus an interpreter start-up each) and check
the exit status, the one-line message and that nothing was written. The missing-mujoco case needs a subprocess (a
``mujoco`` module that fails to import, first on PYTHONPATH). Physics tests take the ``mujoco`` fixture.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import load_script
from cortex_ik.checkpoint import load_checkpoint, save_checkpoint
from cortex_ik.training import BabbleConfig, Trainer

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data"
BABBLE = ROOT / "train" / "babble.py"
REACH = ROOT / "eval" / "reach.py"
USER_PLANT = ROOT / "examples" / "user_plant_finger.py"
TOY_FINGER = DATA / "toy_finger.xml"
TWO_FINGERS = DATA / "toy_two_fingers.xml"
SHADOW_FF = ROOT / "robots" / "shadow_ff.urdf"
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}
TINY = ["--movements", "300", "--eval-points", "1", "--no-progress"]
#: The toy finger's start fingertip in the palm frame (the paper's p0): a reachable target 5 mm away, and a far one.
REACHABLE = (0.033, -0.05191, 0.14335)
FAR = (0.033, 0.0, 0.3)

babble_script = load_script(BABBLE, "_plant_cli_babble")
reach_script = load_script(REACH, "_plant_cli_reach")


@pytest.fixture(scope="module")
def mujoco():
    return pytest.importorskip("mujoco")


def run(script: Path, *args, env=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(script), *map(str, args)], capture_output=True, text=True,
                          timeout=300, env=env or ENV, cwd=ROOT)


def one_line_error(capsys_or_text, prog: str) -> str:
    """The stderr of a refused command: exactly one line, ``prog: error: ...``, no traceback."""
    text = capsys_or_text if isinstance(capsys_or_text, str) else capsys_or_text.readouterr().err
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert len(lines) == 1, text
    assert lines[0].startswith(f"{prog}: error: ") and "Traceback" not in text, text
    return lines[0]


def refused_babble(capsys, out: Path, *args) -> str:
    """Run babble.py in-process; it must exit 2 with one line and leave no run folder behind."""
    rc = babble_script.cli([*map(str, args), *TINY, "--out", str(out)])
    message = one_line_error(capsys, "babble.py")
    assert rc == 2, message
    assert not out.exists(), f"{out} was written"
    return message


def refused_reach(capsys, out: Path, *args) -> str:
    rc = reach_script.cli([*map(str, args), "--out", str(out)])
    message = one_line_error(capsys, "reach.py")
    assert rc == 2, message
    assert not out.exists(), f"{out} was written"
    return message


def targets_csv(path: Path, rows, tip: str = "fftip") -> Path:
    path.write_text("tip,x,y,z\n" + "".join(f"{tip},{x!r},{y!r},{z!r}\n" for x, y, z in rows))
    return path


def read_rows(path: Path) -> tuple[list[str], list[dict]]:
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        return list(reader.fieldnames), list(reader)


def scalar_tags(folder: Path) -> set[str]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tags: set[str] = set()
    for events in sorted(folder.glob("events.out.tfevents.*")):
        acc = EventAccumulator(str(events))
        acc.Reload()
        tags |= set(acc.Tags()["scalars"])
    return tags


def check_run_folder(out: Path, kind: str, tip: str) -> dict:
    assert (out / "checkpoint.pt").is_file() and (out / "hand.png").stat().st_size > 10_000
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["plant"] == kind
    assert list(metrics["fingers"]) == [tip]
    phases = metrics["fingers"][tip]["phases"]
    assert set(phases) == {"early", "middle", "late"} and phases["late"]["n"] == 18
    tags = scalar_tags(out)
    assert f"reach_error_mm/{tip}" in tags and "reach_error_mm/without_vision" in tags  # the position model's loop
    assert metrics["fingers"][tip]["final"]["blind_error_mm_mean"] >= 0
    assert load_checkpoint(out / "checkpoint.pt")["plant"]["kind"] == kind
    return metrics


# -------------------------------------------------------------------------------------------- training runs
@pytest.fixture(scope="module")
def user_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("user") / "run"
    proc = run(BABBLE, "--plant", USER_PLANT, *TINY, "--out", out)
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.fixture(scope="module")
def toy_run(mujoco, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("toy") / "run"
    proc = run(BABBLE, "--mjcf", TOY_FINGER, *TINY, "--out", out)
    assert proc.returncode == 0, proc.stderr
    return out


def test_babble_on_a_user_plant_writes_the_run_folder(user_run):
    metrics = check_run_folder(user_run, "user", "tip")
    assert metrics["fingers"]["tip"]["joints"] == ["abduction", "mcp", "pip"]
    assert metrics["final"]["reach_error_mm_mean"] < 0.5


def test_babble_on_a_mujoco_model_writes_the_run_folder_with_physics_timing(toy_run):
    metrics = check_run_folder(toy_run, "mujoco", "fftip")
    assert metrics["fingers"]["fftip"]["joints"] == ["A_J4", "A_J3", "A_J0"]
    timing = metrics["timing"]
    assert timing["physics_steps"] > 0 and timing["physics_steps_per_s"] > 0 and 0 < timing["physics_share"] <= 1


# ---------------------------------------------------------------------------------- eval/reach.py and trace
@pytest.fixture(scope="module")
def toy_reach(toy_run, tmp_path_factory):
    """eval/reach.py (a subprocess) on the toy run: a reachable row and a far one, traced."""
    folder = tmp_path_factory.mktemp("reach")
    targets = targets_csv(folder / "targets.csv", [REACHABLE, FAR])
    out, trace = folder / "out.csv", folder / "trace"
    proc = run(REACH, "--checkpoint", toy_run / "checkpoint.pt", "--targets", targets, "--out", out,
               "--trace", trace)
    assert proc.returncode == 0, proc.stderr
    return out, trace


def test_reach_writes_a_command_column_per_actuator(toy_reach):
    header, rows = read_rows(toy_reach[0])
    assert header == ["tip", "x", "y", "z", "A_J4", "A_J3", "A_J0", "tip_x", "tip_y", "tip_z", "error_mm", "reached",
                      "steps", "peak_speed"]
    assert [r["tip"] for r in rows] == ["fftip", "fftip"]
    assert [r["reached"] for r in rows] == ["true", "false"]
    for row, target in zip(rows, (REACHABLE, FAR), strict=True):
        values = {k: float(v) for k, v in row.items() if k not in ("tip", "reached")}
        assert all(np.isfinite(list(values.values())))
        tip = np.array([values["tip_x"], values["tip_y"], values["tip_z"]])
        assert values["error_mm"] == pytest.approx(1000 * np.linalg.norm(tip - np.array(target)), rel=1e-9)
    assert float(rows[0]["error_mm"]) < 0.1 and float(rows[1]["error_mm"]) > 50


def test_reach_with_submovements_in_a_plant_tries_again_only_where_it_missed(toy_run, toy_reach, tmp_path, capsys):
    """--submovements N on a command plant: a row that ended within 0.1 mm makes none (and ends as without them);
    the far one, out of reach, makes all N and still misses; a perturbation with them is refused."""
    targets = targets_csv(tmp_path / "targets.csv", [REACHABLE, FAR])
    out = tmp_path / "sub.csv"
    args = ["--checkpoint", toy_run / "checkpoint.pt", "--targets", targets]
    assert reach_script.cli([*map(str, args), "--out", str(out), "--submovements", "2"]) == 0
    header, rows = read_rows(out)
    plain_header, plain = read_rows(toy_reach[0])
    assert header == [*plain_header, "submovements"]
    assert [r["submovements"] for r in rows] == ["0", "2"]
    assert [r["reached"] for r in rows] == ["true", "false"]
    assert float(rows[0]["error_mm"]) < 0.1
    capsys.readouterr()
    message = refused_reach(capsys, tmp_path / "no.csv", *args, "--submovements", "1", "--delay", "50")
    assert "--submovements: expected 0 with a perturbation" in message


def test_reach_in_a_plant_makes_submovements_by_default_from_the_runs_babbled_memory(toy_run, toy_reach, tmp_path):
    """By default a command plant's row that misses makes up to 4 corrective submovements from the memory its run
    babbled: the default's rows are --submovements 4's without the column; a checkpoint saved before the memory
    (none in it) reaches in one movement by default, as --submovements 0 does."""
    import torch

    targets = targets_csv(tmp_path / "targets.csv", [REACHABLE, FAR])
    args = ["--checkpoint", str(toy_run / "checkpoint.pt"), "--targets", str(targets)]
    four = tmp_path / "four.csv"
    assert reach_script.cli([*args, "--out", str(four), "--submovements", "4"]) == 0
    header, rows = read_rows(four)
    default_header, default = read_rows(toy_reach[0])
    assert header == [*default_header, "submovements"] and [r["submovements"] for r in rows] == ["0", "4"]
    assert [{k: r[k] for k in default_header} for r in rows] == default
    old = torch.load(toy_run / "checkpoint.pt", weights_only=False)
    assert "posture_memory" in old
    del old["posture_memory"]
    torch.save(old, tmp_path / "old.pt")
    args = ["--checkpoint", str(tmp_path / "old.pt"), "--targets", str(targets)]
    assert reach_script.cli([*args, "--out", str(tmp_path / "old.csv")]) == 0
    assert reach_script.cli([*args, "--out", str(tmp_path / "one.csv"), "--submovements", "0"]) == 0
    assert read_rows(tmp_path / "old.csv") == read_rows(tmp_path / "one.csv")
    assert read_rows(tmp_path / "old.csv")[1] != default  # the far row ends elsewhere in one movement


def test_reach_hold_gain_in_a_plant_and_its_refusals(toy_run, toy_reach, tmp_path, capsys):
    """--hold-gain 1 reaches with the GO signal alone (the movement the same, its end another); a gain below 1, a
    non-finite one, or one given for a URDF checkpoint is a one-line error with nothing written."""
    targets = targets_csv(tmp_path / "targets.csv", [REACHABLE, FAR])
    args = ["--checkpoint", toy_run / "checkpoint.pt", "--targets", targets]
    out = tmp_path / "plain.csv"
    assert reach_script.cli([*map(str, args), "--out", str(out), "--hold-gain", "1"]) == 0
    header, rows = read_rows(out)
    default_header, default = read_rows(toy_reach[0])
    assert header == default_header and [r["reached"] for r in rows] == ["true", "false"]
    assert rows[0]["error_mm"] != default[0]["error_mm"]  # the hold changed where it ends
    capsys.readouterr()
    for bad in ("0.5", "inf", "nan"):
        message = refused_reach(capsys, tmp_path / "no.csv", *args, "--hold-gain", bad)
        assert "--hold-gain: expected a finite number >= 1" in message
    urdf = targets_csv(tmp_path / "urdf.csv", [(0.033, -0.05, 0.14)], tip="ffdistal")
    message = refused_reach(capsys, tmp_path / "no.csv", "--targets", urdf, "--hold-gain", "2")
    assert "--hold-gain: only for a checkpoint trained on a command plant" in message


def test_the_trace_is_in_the_documented_formats(mujoco, toy_reach):
    _, trace = toy_reach
    meta = json.loads((trace / "meta.json").read_text())
    for key in ("physics_steps_per_command", "timestep", "control_period", "model", "model_sha256", "mujoco"):
        assert key in meta, key
    assert meta["model_sha256"] == hashlib.sha256(Path(meta["model"]).read_bytes()).hexdigest()
    assert meta["mujoco"] == mujoco.__version__
    assert meta["control_period"] == pytest.approx(meta["timestep"] * meta["physics_steps_per_command"])
    model = mujoco.MjModel.from_xml_path(meta["model"])
    header, states = read_rows(trace / "initial_state.csv")
    assert header == ["row", "state"] and [s["row"] for s in states] == ["0", "1"]
    size = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_INTEGRATION)
    assert all(len(s["state"].split(" ")) == size for s in states)
    header, commands = read_rows(trace / "commands.csv")
    assert header == ["row", "step", "t", *[model.actuator(i).name for i in range(model.nu)]]
    ends = meta["end_steps"]  # each row's own end; the batch's is the latest
    assert len(ends) == 2 and max(ends) == meta["end_step"]
    for row, end in zip(("0", "1"), ends, strict=True):
        steps = [int(c["step"]) for c in commands if c["row"] == row]
        assert steps == list(range(end))
    # by default the far row, which misses, makes corrective submovements: it ends after the reachable one
    assert ends[1] > ends[0]


def _tip_in_base(mujoco, model, data, site: int, base: int) -> np.ndarray:
    """mj_kinematics, then the site's position in the base body's frame, metres."""
    mujoco.mj_kinematics(model, data)
    return (data.site_xpos[site] - data.xpos[base]) @ data.xmat[base].reshape(3, 3)


def test_replaying_the_trace_with_mujoco_alone_gives_the_reported_fingertips(mujoco, toy_reach):
    """A fresh MjData of the file, mj_setState(INTEGRATION), each row's ctrl held physics_steps_per_command steps,
    then mj_kinematics: the tip site in the base body's frame is O.csv's tip_x, tip_y, tip_z to 1e-6 m. The fingertip
    path replayed step by step also gives O.csv's peak_speed: the end point a servo settles at barely depends on where
    the reach started (a 1e-4 relative error in the initial state moves it by 3e-11 m), the path does."""
    out, trace = toy_reach
    meta = json.loads((trace / "meta.json").read_text())
    model = mujoco.MjModel.from_xml_path(meta["model"])
    _, states = read_rows(trace / "initial_state.csv")
    _, commands = read_rows(trace / "commands.csv")
    _, rows = read_rows(out)
    actuators = [model.actuator(i).name for i in range(model.nu)]
    site, base = model.site(meta["tips"][0]).id, model.body(meta["base"]).id
    end = meta.get("end_step")
    for b, row in enumerate(rows):
        data = mujoco.MjData(model)
        state = np.array([float(v) for v in states[b]["state"].split(" ")])
        mujoco.mj_setState(model, data, state, mujoco.mjtState.mjSTATE_INTEGRATION)

        path = [_tip_in_base(mujoco, model, data, site, base)]
        mine = [c for c in commands if int(c["row"]) == b and (end is None or int(c["step"]) < end)]
        for c in sorted(mine, key=lambda c: int(c["step"])):
            data.ctrl[:] = [float(c[name]) for name in actuators]
            for _ in range(meta["physics_steps_per_command"]):
                mujoco.mj_step(model, data)
            path.append(_tip_in_base(mujoco, model, data, site, base))
        reported = np.array([float(row["tip_x"]), float(row["tip_y"]), float(row["tip_z"])])
        np.testing.assert_allclose(path[-1], reported, rtol=0, atol=1e-6)
        speed = np.linalg.norm(np.diff(np.stack(path), axis=0), axis=1) / meta["control_period"]  # m/s
        assert speed.max() == pytest.approx(float(row["peak_speed"]), rel=1e-9)  # the same physics, step by step
    assert float(rows[1]["error_mm"]) > 50  # the far row moved far from its start too: not a trivial replay


def test_a_trace_with_submovements_replays_each_row_to_its_own_end(mujoco, toy_run, tmp_path):
    """--trace with --submovements: the far row corrects while the reachable one holds on, and O.csv reports each at
    the end of its own reach; each row's commands stop there (meta.json's end_steps), so replaying all of them gives
    the reported fingertip."""
    targets = targets_csv(tmp_path / "targets.csv", [REACHABLE, FAR])
    out, trace = tmp_path / "out.csv", tmp_path / "trace"
    assert reach_script.cli(["--checkpoint", str(toy_run / "checkpoint.pt"), "--targets", str(targets), "--out",
                             str(out), "--trace", str(trace), "--submovements", "1"]) == 0
    meta = json.loads((trace / "meta.json").read_text())
    model = mujoco.MjModel.from_xml_path(meta["model"])
    _, states = read_rows(trace / "initial_state.csv")
    _, commands = read_rows(trace / "commands.csv")
    _, rows = read_rows(out)
    assert [r["submovements"] for r in rows] == ["0", "1"]
    ends = meta["end_steps"]
    assert ends[0] < ends[1] == meta["end_step"]
    actuators = [model.actuator(i).name for i in range(model.nu)]
    site, base = model.site(meta["tips"][0]).id, model.body(meta["base"]).id
    for b, row in enumerate(rows):
        data = mujoco.MjData(model)
        mujoco.mj_setState(model, data, np.array([float(v) for v in states[b]["state"].split(" ")]),
                           mujoco.mjtState.mjSTATE_INTEGRATION)
        mine = sorted((c for c in commands if int(c["row"]) == b), key=lambda c: int(c["step"]))
        assert [int(c["step"]) for c in mine] == list(range(ends[b]))
        for c in mine:
            data.ctrl[:] = [float(c[name]) for name in actuators]
            for _ in range(meta["physics_steps_per_command"]):
                mujoco.mj_step(model, data)
        reported = np.array([float(row["tip_x"]), float(row["tip_y"]), float(row["tip_z"])])
        np.testing.assert_allclose(_tip_in_base(mujoco, model, data, site, base), reported, rtol=0, atol=1e-6)


# ------------------------------------------------------------------------------------------------ baselines
def _reaches_the_reachable_target(toy_run, tmp_path, capsys, controller: str, label: str) -> None:
    """eval/reach.py --controller ``controller`` in the toy finger: it says ``label`` and reaches REACHABLE."""
    out = tmp_path / "out.csv"
    rc = reach_script.cli(["--checkpoint", str(toy_run / "checkpoint.pt"), "--targets",
                           str(targets_csv(tmp_path / "t.csv", [REACHABLE])), "--out", str(out), "--controller",
                           controller])
    assert rc == 0, capsys.readouterr().err
    assert f"({label}, mujoco plant)" in capsys.readouterr().out
    _, rows = read_rows(out)
    assert rows[0]["reached"] == "true" and float(rows[0]["error_mm"]) < 0.1


def test_the_simulator_jacobian_baseline_reaches_in_the_toy_finger(toy_run, tmp_path, capsys):
    _reaches_the_reachable_target(toy_run, tmp_path, capsys, "mujoco", "mujoco-pinv")


def test_g_corrected_by_the_forward_model_reaches_in_the_toy_finger(toy_run, tmp_path, capsys):
    """--controller corrected, G + A+(I - AG) with the run's forward model of the commands; the run measured it."""
    _reaches_the_reachable_target(toy_run, tmp_path, capsys, "corrected", "corrected")
    final = json.loads((toy_run / "metrics.json").read_text())["fingers"]["fftip"]["final"]
    assert set(final["corrected"]) >= {"reach_error_mm_mean", "open_loop_error_mm_mean", "inverse_error"}


def test_urdf_baselines_refuse_a_urdf_without_the_plants_tip_or_joints(toy_run, tmp_path, capsys):
    """toy_finger.xml names its joints J4..J1 and its tip fftip, which no shipped URDF has."""
    targets = targets_csv(tmp_path / "t.csv", [REACHABLE])
    common = ["--checkpoint", toy_run / "checkpoint.pt", "--targets", targets, "--controller", "pinv"]
    message = refused_reach(capsys, tmp_path / "o1.csv", *common, "--urdf", SHADOW_FF)
    assert "tip: link 'fftip' is not in shadow_ff.urdf" in message and "rh_fftip" in message
    renamed = tmp_path / "ff_fftip.urdf"  # the Shadow FF with the toy's tip name but Shadow's joint names
    renamed.write_text(SHADOW_FF.read_text().replace('"rh_fftip"', '"fftip"'))
    message = refused_reach(capsys, tmp_path / "o2.csv", *common, "--urdf", renamed)
    assert "urdf: ff_fftip.urdf has no joint 'J4' of this plant" in message


@pytest.fixture(scope="module")
def shadow_named_checkpoint(mujoco, tmp_path_factory) -> Path:
    """The first finger of toy_two_fingers.xml (Shadow's rh_FF names, base palm): an untrained network is enough for
    the URDF baselines, which read only the plant's names, its senses and robots/shadow_ff.urdf."""
    trainer = Trainer(BabbleConfig(plant="mujoco", model=str(TWO_FINGERS), tips=("rh_fftip",), base="palm",
                                   movements=100, batch=4, eval_points=1))
    path = tmp_path_factory.mktemp("two") / "checkpoint.pt"
    save_checkpoint(path, trainer)
    return path


@pytest.mark.parametrize("controller", ["pinv", "dls"])
def test_urdf_baselines_mapped_onto_the_actuators_reach_in_physics(shadow_named_checkpoint, tmp_path, capsys,
                                                                   controller):
    out = tmp_path / "out.csv"
    rc = reach_script.cli(["--checkpoint", str(shadow_named_checkpoint), "--targets",
                           str(targets_csv(tmp_path / "t.csv", [REACHABLE], tip="rh_fftip")), "--out", str(out),
                           "--controller", controller, "--urdf", str(SHADOW_FF)])
    assert rc == 0, capsys.readouterr().err
    assert f"(urdf-{controller}, mujoco plant)" in capsys.readouterr().out
    header, rows = read_rows(out)
    assert header[4:7] == ["rh_A_FFJ4", "rh_A_FFJ3", "rh_A_FFJ0"]
    assert rows[0]["reached"] == "true" and float(rows[0]["error_mm"]) < 0.1


# ------------------------------------------------------------------------------------------------ bad input
def test_an_mjcf_that_does_not_compile(mujoco, tmp_path, capsys):
    bad = tmp_path / "bad.xml"
    bad.write_text(TOY_FINGER.read_text().replace('<geom name="palm_box"', '<geom typo="1" name="palm_box"'))
    message = refused_babble(capsys, tmp_path / "run", "--mjcf", bad)
    assert f"mjcf: {bad}: " in message and "unrecognized attribute: 'typo'" in message  # MuJoCo's own words


def test_a_tip_site_that_does_not_exist_lists_close_names(mujoco, tmp_path, capsys):
    message = refused_babble(capsys, tmp_path / "run", "--mjcf", TOY_FINGER, "--tip", "fftp")
    assert "tips: no site 'fftp'; did you mean 'fftip'" in message


def test_a_start_name_that_is_neither_joint_nor_actuator(mujoco, toy_run, tmp_path, capsys):
    message = refused_babble(capsys, tmp_path / "run", "--mjcf", TOY_FINGER, "--start", "XJ3=10")
    assert "'XJ3' is neither a joint nor an actuator" in message and "'J3'" in message
    message = refused_reach(capsys, tmp_path / "o.csv", "--checkpoint", toy_run / "checkpoint.pt", "--targets",
                            targets_csv(tmp_path / "t.csv", [REACHABLE]), "--start", "XJ3=10")
    assert "'XJ3' is neither a joint nor an actuator" in message


def test_a_clamp_name_that_is_neither_joint_nor_actuator(toy_run, tmp_path, capsys):
    targets = targets_csv(tmp_path / "t.csv", [REACHABLE])
    message = refused_reach(capsys, tmp_path / "o.csv", "--checkpoint", toy_run / "checkpoint.pt", "--targets",
                            targets, "--clamp", "XJ3")
    assert "--clamp: 'XJ3' is neither a joint nor an actuator of this plant" in message and "'A_J3'" in message
    message = refused_reach(capsys, tmp_path / "o.csv", "--checkpoint", toy_run / "checkpoint.pt", "--targets",
                            targets, "--clamp", "J3=120")
    assert "outside its command range" in message  # J3 is A_J3's joint: clamped through it, range-checked


def test_an_actuator_that_is_not_a_position_servo_is_named(mujoco, tmp_path, capsys):
    motor = tmp_path / "motor.xml"
    motor.write_text("""<mujoco model="motor_finger">
  <worldbody>
    <body name="palm">
      <geom type="box" size="0.02 0.01 0.02"/>
      <body name="link" pos="0 0 0.03">
        <joint name="hinge" type="hinge" axis="1 0 0" range="-1 1" damping="0.01"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.05" size="0.008"/>
        <site name="tip" pos="0 0 0.05"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="spin" joint="hinge" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
""")
    message = refused_babble(capsys, tmp_path / "run", "--mjcf", motor)
    assert "actuator 'spin'" in message and "not a position servo" in message
    assert "motor and velocity actuators are not supported" in message


def test_a_user_plant_file_without_make_plant(tmp_path, capsys):
    bad = tmp_path / "robot.py"
    bad.write_text("import numpy as np\n\n\ndef make_robot(batch):\n    return None\n")
    message = refused_babble(capsys, tmp_path / "run", "--plant", bad)
    assert f"--plant: {str(bad)!r} defines no make_plant(batch) function" in message


def test_a_physics_checkpoint_whose_model_file_changed(mujoco, tmp_path, capsys):
    model = tmp_path / "finger.xml"
    shutil.copy(TOY_FINGER, model)
    trainer = Trainer(BabbleConfig(plant="mujoco", model=str(model), movements=100, batch=4, eval_points=1))
    ckpt = tmp_path / "checkpoint.pt"
    save_checkpoint(ckpt, trainer)
    targets = targets_csv(tmp_path / "t.csv", [REACHABLE])
    probe = tmp_path / "probe.csv"
    assert reach_script.cli(["--checkpoint", str(ckpt), "--targets", str(targets), "--out", str(probe)]) == 0
    capsys.readouterr()
    model.write_text(model.read_text() + "<!-- edited after training -->\n")
    message = refused_reach(capsys, tmp_path / "o.csv", "--checkpoint", ckpt, "--targets", targets)
    assert f"plant: {str(model)!r} (sha256 " in message and "is not the model file this checkpoint was trained on" \
        in message


def without_mujoco(tmp_path: Path) -> dict:
    """The environment of a subprocess in which ``import mujoco`` fails as it does without the [sim] extra."""
    shim = tmp_path / "shim"
    shim.mkdir()
    (shim / "mujoco.py").write_text("raise ModuleNotFoundError('No module named mujoco', name='mujoco')\n")
    return {**ENV, "PYTHONPATH": os.pathsep.join([str(shim), ENV.get("PYTHONPATH", "")]).rstrip(os.pathsep)}


def test_mujoco_not_installed(tmp_path):
    env = without_mujoco(tmp_path)
    out = tmp_path / "run"
    proc = run(BABBLE, "--mjcf", TOY_FINGER, *TINY, "--out", out, env=env)
    assert proc.returncode == 2
    assert one_line_error(proc.stderr, "babble.py") == 'babble.py: error: mujoco is not installed: pip install -e ' \
        '".[sim]"'
    assert not out.exists()
    proc = run(BABBLE, "--plant", USER_PLANT, *TINY, "--movements", "100", "--out", out, env=env)
    assert proc.returncode == 0, proc.stderr  # a user plant needs no mujoco


def test_mujoco_not_installed_when_reaching_in_a_physics_checkpoint(tmp_path, toy_run):
    out = tmp_path / "out.csv"
    proc = run(REACH, "--checkpoint", toy_run / "checkpoint.pt", "--targets",
               targets_csv(tmp_path / "t.csv", [REACHABLE]), "--out", out, env=without_mujoco(tmp_path))
    assert proc.returncode == 2
    assert 'mujoco is not installed: pip install -e ".[sim]"' in one_line_error(proc.stderr, "reach.py")
    assert not out.exists()


def test_mjcf_and_urdf_together(tmp_path, capsys):
    message = refused_babble(capsys, tmp_path / "run", "--mjcf", TOY_FINGER, "--urdf", SHADOW_FF)
    assert "--urdf and --mjcf: expected at most one robot, got both" in message


def test_direct_ik_on_a_physics_checkpoint_says_where_its_reaches_run(toy_run):
    from cortex_ik import DirectIK

    with pytest.raises(ValueError, match=r"mujoco plant, which has no URDF model .*its reaches run in the plant"):
        DirectIK.from_checkpoint(toy_run / "checkpoint.pt")


# ----------------------------------------------------------------------------------------------------- resume
def _metrics_without_timing(folder: Path) -> dict:
    metrics = json.loads((folder / "metrics.json").read_text())
    metrics.pop("timing")
    return metrics


def test_resume_of_a_finished_plant_run_changes_nothing_but_timing(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["--plant", str(USER_PLANT), "--movements", "300", "--eval-points", "3", "--no-progress"]
    assert babble_script.cli([*args, "--out", str(out)]) == 0
    before = _metrics_without_timing(out)
    history = load_checkpoint(out / "checkpoint.pt")["history"]
    capsys.readouterr()
    assert babble_script.cli(["--resume", str(out), "--no-progress"]) == 0
    assert "resumed at 300" in capsys.readouterr().out
    assert _metrics_without_timing(out) == before
    assert json.loads((out / "metrics.json").read_text())["timing"]["resumed_from_movements"] == 300
    after = load_checkpoint(out / "checkpoint.pt")["history"]
    assert [h["movements"] for h in after] == [h["movements"] for h in history] == [0, 100, 200, 300]
    for a, b in zip(history, after, strict=True):
        torch.testing.assert_close(a["reach_error_mm"], b["reach_error_mm"], rtol=0, atol=0)
    assert babble_script.cli(["--resume", str(out), "--movements", "600"]) == 2
    assert "--resume takes the run's options from its checkpoint; drop --movements" in one_line_error(capsys,
                                                                                                      "babble.py")


def test_an_interrupted_plant_run_resumed_ends_as_the_uninterrupted_one(tmp_path, capsys, monkeypatch):
    args = ["--plant", str(USER_PLANT), "--movements", "300", "--eval-points", "3", "--no-progress"]
    whole = tmp_path / "whole"
    assert babble_script.cli([*args, "--out", str(whole)]) == 0
    writer = babble_script.CheckpointWriter
    real_save, saves = writer.save, []

    def save_then_die(self, trainer, **kwargs):  # killed right after the checkpoint at 100 movements is written
        real_save(self, trainer, **kwargs)
        self.wait()
        saves.append(trainer.movements)
        if trainer.movements == 100:
            raise KeyboardInterrupt

    cut = tmp_path / "cut"
    monkeypatch.setattr(writer, "save", save_then_die)
    assert babble_script.cli([*args, "--out", str(cut)]) == 130
    assert saves == [0, 100] and not (cut / "metrics.json").exists()
    monkeypatch.setattr(writer, "save", real_save)
    capsys.readouterr()
    assert babble_script.cli(["--resume", str(cut), "--no-progress"]) == 0
    assert "resumed at 100" in capsys.readouterr().out
    assert _metrics_without_timing(cut) == _metrics_without_timing(whole)


def test_track_follows_a_path_in_the_plant_with_perturbations(toy_run, tmp_path, capsys):
    track_script = load_script(ROOT / "eval" / "track.py", "_plant_cli_track")
    out = tmp_path / "track.csv"
    args = ["--checkpoint", str(toy_run / "checkpoint.pt"), "--shape", "circle", "--size", "4", "--frequency", "0.5",
            "--duration", "2", "--out", str(out)]
    assert track_script.cli(args) == 0, capsys.readouterr().err
    assert "mujoco plant" in capsys.readouterr().out
    header, rows = read_rows(out)
    assert header == ["t", "x", "y", "z", "A_J4", "A_J3", "A_J0", "tip_x", "tip_y", "tip_z", "error_mm"]
    late = [float(r["error_mm"]) for r in rows if float(r["t"]) > 0.5]
    assert late and max(late) < 1.0  # a 4 mm circle followed to well under a millimetre
    clamped = tmp_path / "clamped.csv"
    assert track_script.cli([*args[:-1], str(clamped), "--clamp", "A_J4", "--delay", "20"]) == 0
    _, rows = read_rows(clamped)
    assert len({r["A_J4"] for r in rows}) == 1  # the locked command never moved
    assert track_script.cli([*args[:-1], str(tmp_path / "x.csv"), "--tool", "0,0,0.01"]) == 2
    assert "--tool" in capsys.readouterr().err and not (tmp_path / "x.csv").exists()
    corrected = tmp_path / "corrected.csv"  # G corrected by the run's forward model of its commands
    assert track_script.cli([*args[:-1], str(corrected), "--controller", "corrected"]) == 0
    assert "corrected, mujoco plant" in capsys.readouterr().out
    late = [float(r["error_mm"]) for r in read_rows(corrected)[1] if float(r["t"]) > 0.5]
    assert late and max(late) < 1.0
    position = tmp_path / "position.csv"  # the run's position model carried onto the commands
    assert track_script.cli([*args[:-1], str(position), "--controller", "position"]) == 0
    assert "position, mujoco plant" in capsys.readouterr().out
    late = [float(r["error_mm"]) for r in read_rows(position)[1] if float(r["t"]) > 0.5]
    assert late and max(late) < 1.0


def test_reach_without_vision_in_physics_and_its_refusals(mujoco, toy_run, tmp_path, capsys):
    """--no-vision on a MuJoCo run: the loop closed on the run's position model of the sensed joints reaches the
    reachable row, its error the sensed fingertip's; with a perturbation, or on a run without the model, one line."""
    targets = targets_csv(tmp_path / "t.csv", [REACHABLE])
    out = tmp_path / "o.csv"
    ckpt = toy_run / "checkpoint.pt"
    assert reach_script.cli(["--checkpoint", str(ckpt), "--targets", str(targets), "--out", str(out),
                             "--no-vision"]) == 0
    assert "without vision" in capsys.readouterr().out
    _, rows = read_rows(out)
    values = {k: float(v) for k, v in rows[0].items() if k not in ("tip", "reached")}
    tip = np.array([values["tip_x"], values["tip_y"], values["tip_z"]])
    assert values["error_mm"] == pytest.approx(1000 * np.linalg.norm(tip - np.array(REACHABLE)), rel=1e-9)
    assert values["error_mm"] < 1.0  # 5 mm away, reached on the model of 300 movements
    message = refused_reach(capsys, tmp_path / "o2.csv", "--checkpoint", ckpt, "--targets", targets, "--no-vision",
                            "--delay", "50")
    assert "--no-vision: expected no perturbation with it" in message
    bare = Trainer(BabbleConfig(plant="mujoco", model=str(TOY_FINGER), movements=100, eval_points=1,
                                position_model=False))
    bare.run()
    save_checkpoint(tmp_path / "bare.pt", bare)
    message = refused_reach(capsys, tmp_path / "o3.csv", "--checkpoint", tmp_path / "bare.pt", "--targets", targets,
                            "--no-vision")
    assert "--no-vision: this checkpoint has no position model of the sensed joints" in message


def test_the_position_controller_is_the_default_on_a_command_plant_and_its_refusals(mujoco, toy_run, tmp_path,
                                                                                    capsys):
    """Without --controller a command plant's run that babbled a position model reaches with it carried onto the
    commands (position); --controller position on a run without one, or on a URDF run, is a one-line error."""
    _reaches_the_reachable_target(toy_run, tmp_path, capsys, "position", "position")
    out = tmp_path / "default.csv"
    targets = targets_csv(tmp_path / "t2.csv", [REACHABLE])
    assert reach_script.cli(["--checkpoint", str(toy_run / "checkpoint.pt"), "--targets", str(targets), "--out",
                             str(out)]) == 0
    assert "(position, mujoco plant)" in capsys.readouterr().out
    bare = Trainer(BabbleConfig(plant="mujoco", model=str(TOY_FINGER), movements=100, eval_points=1,
                                position_model=False))
    bare.run()
    save_checkpoint(tmp_path / "bare.pt", bare)
    message = refused_reach(capsys, tmp_path / "o.csv", "--checkpoint", tmp_path / "bare.pt", "--targets", targets,
                            "--controller", "position")
    assert "--controller position: this checkpoint has no position model of the sensed joints" in message
    assert reach_script.cli(["--checkpoint", str(tmp_path / "bare.pt"), "--targets", str(targets), "--out",
                             str(tmp_path / "bare.csv")]) == 0
    assert "(forward, mujoco plant)" in capsys.readouterr().out  # without the model, the forward model as before
    message = refused_reach(capsys, tmp_path / "o2.csv", "--targets", targets, "--controller", "position")
    assert "--controller position: needs a checkpoint trained on a command plant" in message
