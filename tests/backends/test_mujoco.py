"""The MuJoCo backend: the scene from the robots' files, contact stiffness in N/m in the grasp,
every object event, reproducibility, and the paper's experiments on a second engine."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from coopgrasp.analysis.metrics import compute_metrics
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from tests.conftest import ROOT, run_cli

STABLE = ROOT / "experiments" / "stable_grasp.yaml"
MUJOCO = "backend={type: mujoco}"
HALF_W = 0.025  # half the block's width along the grasp axis (m)


def _runtime(registries, *overrides: str):
    loaded = load_experiment(STABLE, registries, [MUJOCO, "recording.enabled=false", *overrides])
    return build(loaded, registries)


def _depths(runtime, window: slice) -> np.ndarray:
    """Each fingertip's penetration into the block face it presses (m), from the fingertip's
    leading point and the block's centre: (X - centre) . a + W/2."""
    h = runtime.history
    out = []
    for i, ch in enumerate(runtime.channels):
        rel = h.x[window, i] - h.object[window]
        out.append(rel @ ch.approach + HALF_W)
    return np.array(out).T


def _grasp(registries, k: float, mass: float, duration: float, events: str):
    return _runtime(
        registries,
        f"duration_s={duration}",
        f"object.stiffness_n_per_m={k}",
        f"object.mass_kg={mass}",
        f"events={events}",
    )


WITHDRAW = "{type: withdraw_support, when: {all_forces_above_n: 0.8, hold_s: 0.5}}"


@pytest.mark.slow
@pytest.mark.parametrize("mass", [0.03, 0.05])
@pytest.mark.parametrize("k", [400.0, 800.0, 2000.0])
def test_grasp_force_over_penetration_is_the_stiffness(registries, k: float, mass: float) -> None:
    """Two fingers pinch a free block (its support withdrawn, gravity on): at rest, each
    fingertip's true force over its penetration into the block's face, both measured from the
    poses (not from the model's springs), is K_o within 5 %."""
    runtime = _grasp(registries, k, mass, 12.0, f"[{WITHDRAW}]")
    result = run(runtime)
    assert result.status == "completed", result.error
    assert any(e.name == "withdraw_support" for e in result.events)
    h = runtime.history
    last = slice(h.count - 1000, h.count)
    depth = _depths(runtime, last)
    force = h.force_true[last]
    assert np.all(depth > 0) and np.all(force > 0.5)
    ratio = force.mean(axis=0) / depth.mean(axis=0)
    assert ratio == pytest.approx([k, k], rel=0.05), ratio
    assert h.object[h.count - 1, 2] > 0.095  # held: it did not fall


@pytest.mark.slow
def test_stiffness_change_event_changes_force_over_penetration(registries) -> None:
    """After `set_object_stiffness` (800 -> 2000 N/m) mid-grasp, the ratio is the new K_o."""
    change = "{type: set_object_stiffness, t_s: 9.0, stiffness_n_per_m: 2000}"
    runtime = _grasp(registries, 800.0, 0.03, 16.0, f"[{WITHDRAW}, {change}]")
    result = run(runtime)
    assert result.status == "completed", result.error
    h = runtime.history
    for window, k in ((slice(8000, 9000), 800.0), (slice(h.count - 1000, h.count), 2000.0)):
        ratio = h.force_true[window].mean(axis=0) / _depths(runtime, window).mean(axis=0)
        assert ratio == pytest.approx([k, k], rel=0.05), (k, ratio)


# --- the scene ---------------------------------------------------------------------------------


def test_scene_comes_from_the_urdfs_and_robot_yaml(registries) -> None:
    """Motors on the actuated joints only, at the URDF effort limits; the five-bar's closure as
    an equality that holds at home; the fingertips where Pinocchio puts them."""
    import mujoco

    runtime = _runtime(registries, "duration_s=1")
    backend = runtime.backend
    m, d = backend.model, backend.data
    motors = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(m.nu)}
    assert motors == {
        "parallel/left_base/motor",
        "parallel/right_base/motor",
        "serial/joint1/motor",
        "serial/joint2/motor",
        "serial/joint3/motor",
    }
    assert np.allclose(m.actuator_ctrlrange, [[-2.0, 2.0]] * 5)  # the URDFs' effort="2.0"
    # the passive elbows of the five-bar are free joints with the URDF's damping only
    for name in ("parallel/left_elbow", "parallel/right_elbow"):
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        assert m.dof_damping[m.jnt_dofadr[j]] == pytest.approx(0.002)
    assert m.neq == 1 and m.eq_type[0] == mujoco.mjtEq.mjEQ_CONNECT
    a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "parallel/closure0/a")
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "parallel/closure0/b")
    assert np.linalg.norm(d.site_xpos[a] - d.site_xpos[b]) < 1e-9  # closed at home
    for i, kin in enumerate(runtime.kinematics):
        ee = kin.fk(kin.home_q[kin.act]) + 0.008 * runtime.channels[i].approach
        assert np.allclose(backend.read(i).ee_position_m, ee, atol=1e-9)
    assert "scene.mjcf.xml" in runtime.attachments
    mujoco.MjModel.from_xml_string(runtime.attachments["scene.mjcf.xml"].decode())  # loads alone


@pytest.mark.parametrize("rate_hz", [1000, 500])
def test_torques_are_held_for_the_whole_control_period(registries, rate_hz: int) -> None:
    """A torque commanded once acts on every physics step of the tick (a motor drive holds its
    last command): from rest, the serial arm's joint velocities after one tick are those of
    the torque over 1 or 2 steps of 1 ms, from Pinocchio's joint inertia and the URDF's joint
    damping, integrated as MuJoCo's implicitfast does ((M + h D) dv = h (tau - D v))."""
    runtime = _runtime(registries, "duration_s=1", f"rate_hz={rate_hz}", "events=[]")
    backend, kin = runtime.backend, runtime.kinematics[1]
    assert backend.steps_per_tick == 1000 // rate_hz
    tau = np.array([0.0, 0.0, 1e-3])  # N*m on the last joint
    backend.command(0, np.zeros(2))
    backend.command(1, tau)
    mass = kin.joint_inertia(backend.read(1).q_rad)
    h, damping = 0.001, 0.002 * np.eye(3)  # the planar arm's URDF: damping 0.002 N*m*s/rad
    v = np.zeros(3)
    for _ in range(backend.steps_per_tick):
        v = v + np.linalg.solve(mass + h * damping, h * (tau - damping @ v))
    backend.step()
    assert np.allclose(backend.read(1).dq_rad_s, v, rtol=1e-3, atol=1e-9), (
        backend.read(1).dq_rad_s / v
    )


@pytest.mark.slow
def test_closure_holds_while_grasping(registries) -> None:
    """Under the grasp's loads the five-bar's two tips stay together (the connect equality)."""
    import mujoco

    runtime = _runtime(registries, "duration_s=4", "events=[]")
    assert run(runtime).status == "completed"
    m, d = runtime.backend.model, runtime.backend.data
    a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "parallel/closure0/a")
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "parallel/closure0/b")
    assert runtime.history.force_true[-1, 0] > 0.5  # pressing the block
    assert np.linalg.norm(d.site_xpos[a] - d.site_xpos[b]) < 2e-5
    # the capabilities agree with the readings: the contact's normal force is the force along
    # the sensor axis; friction holds the block inside its cone; the pose is a unit quaternion
    for i in range(2):
        contact = runtime.backend.true_contact(i)
        assert contact.normal_n == pytest.approx(runtime.history.force_true[-1, i], rel=0.01)
        assert 0.0 < contact.cone_ratio < 0.5
        # the contact sensor's slots say what MuJoCo's contact list says
        normal, tangential = _contact_from_list(runtime.backend, i)
        assert contact.normal_n == pytest.approx(normal, rel=1e-9)
        assert contact.tangential_n == pytest.approx(tangential, rel=1e-6, abs=1e-12)
    position, quat = runtime.backend.object_pose()  # one tick after the history's last row
    assert np.allclose(position, runtime.history.object[-1], atol=1e-5)
    assert np.linalg.norm(quat) == pytest.approx(1.0)
    assert abs(quat[3]) > 0.999  # x, y, z, w: nearly unturned


def _contact_from_list(backend, index: int) -> tuple[float, float]:
    """Robot `index`'s fingertip-pad contacts from MuJoCo's contact list (mj_contactForce):
    normal force summed, friction summed as world vectors, its size."""
    import mujoco

    m, d = backend.model, backend.data
    tips, pads = backend.robots[index].tip_geoms, set(backend._pad_geoms.tolist())
    normal, tangential, wrench = 0.0, np.zeros(3), np.zeros(6)
    for c in range(d.ncon):
        g1, g2 = (int(g) for g in d.contact.geom[c])
        if (g1 in tips and g2 in pads) or (g2 in tips and g1 in pads):
            mujoco.mj_contactForce(m, d, c, wrench)
            frame = d.contact.frame[c].reshape(3, 3)  # rows: normal, two tangents
            normal += wrench[0]
            tangential += frame[1:].T @ wrench[1:3]
    return normal, float(np.linalg.norm(tangential))


def _idle(registries, events: str, duration: float = 0.6):
    """The robots at home (not touching), the block on its support, one event."""
    runtime = _runtime(
        registries,
        f"duration_s={duration}",
        "robots.parallel.trajectory={type: waypoints, points: [{t_s: 0, at: start}]}",
        "robots.serial.trajectory={type: waypoints, points: [{t_s: 0, at: start}]}",
        f"events=[{events}]",
    )
    result = run(runtime)
    assert result.status == "completed", result.error
    return runtime, runtime.history


@pytest.mark.slow
def test_support_withdrawal_drops_an_ungrasped_block(registries) -> None:
    _, h = _idle(registries, "{type: withdraw_support, t_s: 0.1}")
    assert h.object[90, 2] == pytest.approx(0.10, abs=1e-4)
    fall = 0.10 - h.object[100 + 100, 2]  # 0.1 s after the withdrawal
    assert fall == pytest.approx(0.5 * 9.81 * 0.1**2, rel=0.05)  # free fall
    assert h.object[h.count - 1, 2] == pytest.approx(0.03, abs=1e-3)  # on the floor
    _, h = _idle(registries, "{type: target_offset, robot: serial, t_s: 0.1, offset_m: [0, 0, 0]}")
    assert h.object[h.count - 1, 2] == pytest.approx(0.10, abs=1e-4)  # without: it stays


@pytest.mark.slow
def test_push_lifts_the_block_by_the_closed_form(registries) -> None:
    """0.5 N up on a 0.03 kg block for 0.1 s: it rises (0.5 - m g) / m * t^2 / 2 = 34 mm."""
    _, h = _idle(registries, "{type: push_object, t_s: 0.1, force_n: [0, 0, 0.5], duration_s: 0.1}")
    rise = h.object[200, 2] - h.object[100, 2]
    assert rise == pytest.approx(0.5 * (0.5 - 0.03 * 9.81) / 0.03 * 0.1**2, rel=0.03)
    assert abs(h.object[200, 0] - 0.003) < 1e-6  # at the centre: no sideways push, no spin


@pytest.mark.slow
def test_contact_loss_moves_the_block_at_once(registries) -> None:
    _, h = _idle(registries, "{type: contact_loss, t_s: 0.2, offset_m: [0, 0, 0.15]}")
    assert h.object[210, 2] - h.object[190, 2] == pytest.approx(0.15, abs=0.01)


@pytest.mark.slow
def test_friction_change_reaches_the_pads(registries) -> None:
    runtime, _ = _idle(registries, "{type: set_object_friction, t_s: 0.1, friction: 0.05}")
    m = runtime.backend.model
    assert np.all(m.geom_friction[runtime.backend._pad_geoms, 0] == 0.05)


# --- the CLI's --backend ---------------------------------------------------------------------


def test_backend_option_refuses_point_fingers_in_one_line() -> None:
    proc = run_cli("validate", str(ROOT / "experiments/ideal_grasp.yaml"), "--backend", "mujoco")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "ideal_grasp.yaml:" in lines[0] and "--backend mujoco" in lines[0]
    assert "point fingers (no spec:)" in lines[0] and "Traceback" not in proc.stderr
    sweep = run_cli(
        "validate", str(ROOT / "experiments/robustness_sweep.yaml"), "--backend", "mujoco"
    )
    assert sweep.returncode == 2 and len(sweep.stderr.strip().splitlines()) == 1, sweep.stderr


@pytest.mark.slow
def test_backend_option_swaps_in_the_backends_defaults(registries) -> None:
    from coopgrasp.config.components import MujocoBackendConfig

    proc = run_cli(
        "validate", str(STABLE), str(ROOT / "experiments/transport.yaml"), "--backend", "mujoco"
    )
    assert proc.returncode == 0, proc.stderr
    loaded = load_experiment(STABLE, registries, backend="mujoco")
    assert loaded.model.backend == MujocoBackendConfig(type="mujoco")
    bad = run_cli("validate", str(STABLE), "--backend", "mujuco")
    assert bad.returncode == 2 and "did you mean 'mujoco'?" in bad.stderr


@pytest.mark.slow
def test_impossible_first_contact_fails_clearly() -> None:
    """As on pybullet: the block 6 cm from the pinch, no contact, a clear failure, no hang."""
    proc = run_cli(
        "run", str(STABLE), "--backend", "mujoco", "--no-log", "-q", "--duration", "6",
        "--set", "object.position_m=[0.09, 0.25, 0.10]", "--set", "events=[]",
    )  # fmt: skip
    assert proc.returncode == 1
    assert "never touched the object: the admittance law needs a first contact" in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.slow
def test_same_experiment_and_seed_give_the_same_run_bit_for_bit(registries) -> None:
    """Two runs of stable_grasp on MuJoCo in one process log identical joints, torques, forces
    and positions; another seed changes the sensor noise's draw."""

    def history(seed: int) -> dict[str, np.ndarray]:
        runtime = _runtime(registries, "duration_s=3.0", f"seed={seed}")
        result = run(runtime)
        assert result.status == "completed"
        h, n = runtime.history, result.ticks
        return {
            "force": h.force[:n].copy(),
            "force_true": h.force_true[:n].copy(),
            "x": h.x[:n].copy(),
            "object": h.object[:n].copy(),
            "q": np.concatenate([h.q[i][:n] for i in range(2)], axis=1),
            "tau": np.concatenate([h.tau[i][:n] for i in range(2)], axis=1),
        }

    a, b, other = history(7), history(7), history(8)
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    assert a["force_true"].max() > 0.5  # in contact: the comparison covers the grasp
    assert not np.array_equal(a["force"], other["force"])


@pytest.mark.slow
def test_generated_scene_is_attached_to_the_log(registries, tmp_path) -> None:
    import mujoco

    from coopgrasp.recording.reader import read_log

    loaded = load_experiment(STABLE, registries, ["duration_s=0.3"], backend="mujoco")
    runtime = build(loaded, registries)
    log = tmp_path / "mj.mcap"
    assert run(runtime, log_path=log).status == "completed"
    data = read_log(log)
    assert {"parallel.urdf", "serial.urdf", "scene.mjcf.xml"} <= set(data.attachments)
    model = mujoco.MjModel.from_xml_string(data.attachments["scene.mjcf.xml"].decode())
    assert model.nu == 5
    assert data.metadata and "mujoco" in str(data.metadata)


# --- the paper's experiments on MuJoCo (slow) ------------------------------------------------


@pytest.mark.slow
def test_stable_grasp_on_mujoco_holds_recovers_and_reports(tmp_path) -> None:
    """`coopgrasp run experiments/stable_grasp.yaml --backend mujoco`, then `coopgrasp report`:
    1 N +- 5 % on both robots over 15-23.5 s and 28-38 s, back within 3 s of the push, H < W,
    slip < 5 mm."""
    from coopgrasp.recording.reader import read_log

    log = tmp_path / "stable_mujoco.mcap"
    # the experiment's own claims, all of them (its true force within 3 % included)
    ran = run_cli("run", str(STABLE), "--backend", "mujoco", "--out", str(log), "-q", cwd=tmp_path)
    assert ran.returncode == 0, ran.stderr
    assert "grasp held" in ran.stderr
    rep = run_cli("report", str(log), "--out", str(tmp_path / "rep"))
    assert rep.returncode == 0, rep.stderr
    m = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert m["perturbations_s"] == [24.0]
    for f in m["forces"]:
        assert f["recovery_s"][0] is not None and f["recovery_s"][0] < 3.0
        assert abs(f["steady_state_error_n"]) < 0.05
    assert m["max_separation_in_hold_m"] < m["width_m"]
    assert m["slip_m"] < 0.005 and m["grasp_held"]
    data = read_log(log)
    t = data.t_s[: data.count]
    for lo, hi in ((15.0, 23.5), (28.0, 38.0)):
        window = (t >= lo) & (t <= hi)
        force = data.force[: data.count][window]
        assert np.all(np.abs(force - 1.0) <= 0.05), (lo, hi, force.min(0), force.max(0))
    # through the push every fingertip stays on its pad: no step of zero force (a pad that
    # bounced off for one step reset the sensor model's drift; pybullet's least is 0.55 N)
    pushed = (t >= 23.9) & (t <= 30.0)
    assert data.force_true[: data.count][pushed].min() > 0.3


@pytest.mark.slow
def test_transport_on_mujoco_tracks_the_sinusoid_while_holding(registries) -> None:
    loaded = load_experiment(ROOT / "experiments/transport.yaml", registries, backend="mujoco")
    runtime = build(loaded, registries)
    result = run(runtime)
    assert result.status == "completed", result.error
    h = runtime.history
    m = compute_metrics(h, result.events, runtime.grasp_width_m)
    sine = next(
        t for t in runtime.experiment.robots["parallel"].trajectory.terms if t.type == "sinusoid"
    )
    # carried at full amplitude after the forces converged: the transport phase the experiment
    # judges (its force_error_rms window starts at 20 s; the sinusoid runs from before contact)
    moving = h.t_s >= max(sine.start_s + sine.ramp_s, 20.0)
    rms = np.sqrt(np.mean(h.error[: h.count][moving] ** 2, axis=0))
    assert np.all(rms < 0.1), rms
    swing = (h.object[: h.count][moving, 0].max() - h.object[: h.count][moving, 0].min()) / 2
    assert swing == pytest.approx(sine.amplitude_m, rel=0.15)
    assert m.slip_m < 0.005 and m.grasp_held


@pytest.mark.slow
def test_three_fingers_hold_the_cylinder_on_mujoco(registries) -> None:
    """experiments/three_finger.yaml (three arms 120 degrees apart around a cylinder) with
    `--backend mujoco`: every one of its own claims met, the cylinder held against gravity,
    and each finger's true force over its penetration into the curved surface (from the poses:
    the radius less the leading point's distance from the axis) is K_o within 5 %."""
    from coopgrasp.analysis.summary import run_claims

    loaded = load_experiment(
        ROOT / "experiments/three_finger.yaml", registries, ["recording.enabled=false"], "mujoco"
    )
    runtime = build(loaded, registries)
    result = run(runtime)
    assert result.status == "completed", result.error
    claims = run_claims(runtime, result)
    assert len(claims) == 5 and all(c.passed for c in claims), claims
    h = runtime.history
    last = slice(h.count - 1000, h.count)
    depth = 0.025 - h.gap[last]  # gap: (axis - leading point) . approach
    ratio = h.force_true[last].mean(axis=0) / depth.mean(axis=0)
    assert ratio == pytest.approx([800.0] * 3, rel=0.05), ratio
    m = compute_metrics(h, result.events, runtime.grasp_width_m)
    assert m.grasp_held and m.slip_m < 0.001


ROBOT_SWEEP = f"""
name: mujoco_small
base: {ROOT}/experiments/stable_grasp.yaml
overrides: [duration_s=25, "events=[{{type: withdraw_support, when: {{all_forces_above_n: 0.8, hold_s: 0.5}}}}]"]
axes:
  - {{path: object.stiffness_n_per_m, values: [0.3, 3.0], scale: 800.0, label: k}}
  - {{path: "object.position_m[0]", values: [-0.002, 0.008], label: x}}
"""


@pytest.mark.slow
def test_robustness_sweep_runs_on_mujoco(write, tmp_path) -> None:
    """The paper's claim on a second engine: soft and stiff blocks, off by -5 and +5 mm."""
    from coopgrasp.analysis.sweep import SweepConfig, run_sweep
    from coopgrasp.config.load import validate_doc
    from coopgrasp.config.yamldoc import parse_file

    sweep = validate_doc(parse_file(write("sweep.yaml", ROBOT_SWEEP)), SweepConfig)
    rows = run_sweep(sweep, tmp_path / "out", workers=2, backend="mujoco")
    assert len(rows) == 4
    for row in rows:
        assert row["status"] == "completed" and row["grasp_held"], row
        assert row["steady_state_error_n"] < 0.05 and row["slip_mm"] < 5.0, row


# --- meshes MuJoCo cannot read ---------------------------------------------------------------


def _robot_with_mesh(tmp_path, mesh_name: str) -> None:
    """A copy of the planar arm whose last bar is drawn and collides as a mesh file."""
    src = ROOT / "robots" / "planar_3r"
    urdf = (src / "planar_3r.urdf").read_text()
    bar = '<geometry><box size="0.07 0.02 0.009525"/></geometry>'
    assert bar in urdf
    urdf = urdf.replace(bar, f'<geometry><mesh filename="{mesh_name}"/></geometry>', 1)
    (tmp_path / "arm.urdf").write_text(urdf)
    spec = (src / "robot.yaml").read_text().replace("urdf: planar_3r.urdf", "urdf: arm.urdf")
    (tmp_path / "robot.yaml").write_text(spec)


def _collada_box(size: tuple[float, float, float], unit_m: float = 1.0) -> str:
    """A Collada document of one box (12 triangles), lengths in units of `unit_m` metres."""
    corners = [
        [sx * s / 2 / unit_m for sx, s in zip(signs, size, strict=True)]
        for signs in itertools.product((-1, 1), repeat=3)
    ]
    faces = [
        (0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
        (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3),
    ]  # fmt: skip
    pos = " ".join(f"{v:.9g}" for c in corners for v in c)
    idx = " ".join(str(i) for f in faces for i in f)
    return f"""<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="unit" meter="{unit_m}"/><up_axis>Z_UP</up_axis></asset>
  <library_geometries><geometry id="box"><mesh>
    <source id="box-pos"><float_array id="box-arr" count="24">{pos}</float_array>
      <technique_common><accessor source="#box-arr" count="8" stride="3">
        <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
      </accessor></technique_common></source>
    <vertices id="box-vtx"><input semantic="POSITION" source="#box-pos"/></vertices>
    <triangles count="12"><input semantic="VERTEX" source="#box-vtx" offset="0"/><p>{idx}</p></triangles>
  </mesh></geometry></library_geometries>
  <library_visual_scenes><visual_scene id="scene"><node id="n">
    <instance_geometry url="#box"/></node></visual_scene></library_visual_scenes>
  <scene><instance_visual_scene url="#scene"/></scene>
</COLLADA>"""


@pytest.mark.slow
def test_collada_meshes_are_converted_once_and_cached(registries, tmp_path, monkeypatch) -> None:
    """A .dae in millimetres: converted to a cached STL in metres (Collada's unit applied)."""
    monkeypatch.setenv("COOPGRASP_CACHE", str(tmp_path / "cache"))
    (tmp_path / "bar.dae").write_text(_collada_box((0.07, 0.02, 0.009525), unit_m=0.001))
    _robot_with_mesh(tmp_path, "bar.dae")
    spec = f"robots.serial.spec=!include {tmp_path / 'robot.yaml'}"
    runtime = _runtime(registries, "duration_s=0.1", spec)
    stl = list((tmp_path / "cache" / "meshes").glob("bar-*.stl"))
    assert len(stl) == 1
    m = runtime.backend.model
    assert m.nmesh == 1
    extent = m.mesh_vert.max(axis=0) - m.mesh_vert.min(axis=0)
    assert np.allclose(sorted(extent), sorted([0.07, 0.02, 0.009525]), rtol=1e-4)
    assert run(runtime).status == "completed"
    stamp = stl[0].stat().st_mtime_ns
    _runtime(registries, "duration_s=0.1", spec).backend.close()
    assert stl[0].stat().st_mtime_ns == stamp  # the second build reads the cache


def test_a_mesh_format_nothing_reads_is_a_located_error(registries, tmp_path) -> None:
    from coopgrasp.config.errors import ConfigError

    (tmp_path / "bar.3ds").write_bytes(b"not a mesh MuJoCo reads")
    _robot_with_mesh(tmp_path, "bar.3ds")
    with pytest.raises(ConfigError) as err:
        _runtime(registries, f"robots.serial.spec=!include {tmp_path / 'robot.yaml'}")
    text = str(err.value)
    assert "robot.yaml:" in text and "robots.serial.spec.urdf" in text
    assert "bar.3ds" in text and ".dae" in text and ".stl" in text


@pytest.mark.slow
def test_sweep_command_takes_the_backend_option(write, tmp_path) -> None:
    """`coopgrasp sweep FILE --backend mujoco`: every point on MuJoCo, its own default folder."""
    sweep = write(
        "one.yaml",
        f"""
        name: one
        base: {STABLE}
        overrides: [duration_s=0.2, "events=[]"]
        axes: [{{path: seed, values: [1]}}]
        """,
    )
    proc = run_cli("sweep", str(sweep), "--backend", "mujoco", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    rows = (tmp_path / "logs" / "sweeps" / "one-mujoco" / "points.jsonl").read_text().splitlines()
    assert len(rows) == 1 and json.loads(rows[0])["status"] == "completed"


@pytest.mark.slow
def test_without_the_friction_defaults_the_block_creeps_out(registries) -> None:
    """Why impratio 10 and no-slip are the defaults: with MuJoCo's own (impratio 1, no no-slip)
    the soft friction lets the held block creep down more than 5 mm in 30 s (6.5 mm measured,
    0.23 mm/s; 0.01 mm with the defaults over 40 s)."""
    loaded = load_experiment(
        STABLE,
        registries,
        [
            "recording.enabled=false",
            "duration_s=30",
            "backend={type: mujoco, impratio: 1, noslip_iterations: 0}",
        ],
    )
    runtime = build(loaded, registries)
    result = run(runtime)
    m = compute_metrics(runtime.history, result.events, runtime.grasp_width_m)
    assert m.slip_m > 0.005 and not m.grasp_held, m.slip_m
