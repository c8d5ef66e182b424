"""The compiled servo loop fails in Python, never in C: MuJoCo errors, bad arrays, changed bindings, threads.

`puma_env.episodes.native` calls `mj_step` outside the bindings' error
interception, where a MuJoCo error would end the process. These tests make
each kind of failure happen and check that it is a Python exception.
"""

import subprocess
import sys
import threading
from pathlib import Path

import mujoco
import numpy as np
import pytest

from puma_env.episodes import hardware, native
from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import untuned_gains
from puma_env.episodes.servo import ServoLaw, ServoSettings
from puma_env.model import params

ROOT = Path(__file__).resolve().parents[1]
SMALL_ARENA = 3300
"""Bytes of arena: the step at rest at q = 0 fits, a step with joint 1 beyond its limit overflows the stack."""

OVERFLOW_SCRIPT = f"""
import mujoco, numpy as np
import puma_env.episodes.hardware as hardware
from puma_env.episodes.engine import Episode
from puma_env.model.mjcf import build_mjcf

def small_model(options, inputs):
    xml = build_mjcf(options, inputs=inputs).replace("<option", '<size memory="{SMALL_ARENA}"/><option', 1)
    return mujoco.MjModel.from_xml_string(xml)

hardware.load_model = small_model
beyond_joint_1_limit = np.array([2.9, 0, 0, 0, 0, 0])
try:
    with Episode(preset="hardware", duration=0.05, start_on_path=False, ms_bound=None,
                 initial_q=beyond_joint_1_limit) as episode:
        episode.run(np.tile(episode.setup.untuned_gains, (2, 1)), nthread=2)
except ValueError as err:
    print("raised:", err)
print("still running")
"""


def test_a_model_that_overflows_its_stack_in_the_loop_raises_and_writes_no_log(tmp_path):
    done = subprocess.run([sys.executable, "-c", OVERFLOW_SCRIPT], capture_output=True, text=True, cwd=tmp_path,
                          env={"PYTHONPATH": str(ROOT), "PATH": ""}, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "raised: the model's memory (3300 bytes of arena)" in done.stdout
    assert "still running" in done.stdout
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_the_project_model_passes_the_memory_check_and_a_small_one_does_not():
    native.check_step_memory(Episode(preset="hardware", duration=0.01).servo.model)
    from puma_env.model.mjcf import build_mjcf

    xml = build_mjcf(inputs="voltage").replace("<option", f'<size memory="{SMALL_ARENA}"/><option', 1)
    with pytest.raises(ValueError, match="cannot hold"):
        native.check_step_memory(mujoco.MjModel.from_xml_string(xml))
    with_contacts = build_mjcf(inputs="voltage").replace('contact="disable"', 'contact="enable"')
    with pytest.raises(ValueError, match="contacts disabled"):
        native.check_step_memory(mujoco.MjModel.from_xml_string(with_contacts))


def test_changed_bindings_refuse_the_import_with_the_tested_versions(monkeypatch):
    monkeypatch.setattr(native, "_mj_step", lambda model, data: None)
    with pytest.raises(ImportError, match=r"differs from mujoco\.mj_step.*tested with mujoco 4\.0\.1"):
        native._check_bindings()
    monkeypatch.setattr(native, "_mj_state_size", lambda model, spec: -1)
    with pytest.raises(ImportError, match="does not point at the model"):
        native._check_bindings()


def _law(n):
    k0 = untuned_gains()
    return ServoLaw(ServoSettings(delay=True), *(np.tile(k0[6 * i: 6 * i + 6], (n, 1)) for i in range(3)))


@pytest.mark.parametrize(("name", "bad", "says"), [
    ("q_ref", np.zeros((2, 6)), r"q_ref must have shape \(6,\) or \(1, 6\) or \(4, 6\), got \(2, 6\)"),
    ("extra", np.zeros((4, 5)), r"extra must have shape \(1, 6\) or \(4, 6\), got \(4, 5\)"),
    ("q", np.zeros((4, 6), dtype=complex), "q must hold real numbers"),
    ("out", np.zeros((6, 4)).T, "out must be a writeable C-contiguous float64 array"),
    ("out", np.zeros((4, 6), dtype=np.float32), "out must be a writeable C-contiguous float64 array"),
])
def test_the_law_refuses_arrays_of_the_wrong_shape_dtype_or_layout(name, bad, says):
    arrays = {"q": np.zeros((4, 6)), "qvel": np.zeros((4, 6)), "q_ref": np.zeros(6), "qd_ref": np.zeros(6),
              "extra": None, "out": None, name: bad}
    with pytest.raises(ValueError, match=says):
        _law(4).command(**arrays)


def test_the_law_reads_strided_views_as_their_values():
    states = np.random.default_rng(0).normal(size=(4, 20))
    q, qvel = states[:, 1:7], states[:, 7:13]
    np.testing.assert_array_equal(_law(4).command(q, qvel, np.ones(6), np.zeros(6)).copy(),
                                  _law(4).command(q.copy(), qvel.copy(), np.ones(6), np.zeros(6)))


def _loop_arguments(episode, k=3):
    servo = episode.servo
    group = servo.group(np.tile(untuned_gains(), (k, 1)), np.tile(servo.initial_state, (k, 1)))
    references = (servo.q_ref, servo.qd_ref, servo.joint_torque, servo.disturbance_voltage, False,
                  servo.feedforward, servo.known)
    return servo, group, references


@pytest.mark.parametrize(("change", "says"), [
    (lambda a: {**a, "controls": np.empty((3, 2 * params.NJOINTS - 1))}, r"controls must have shape \(3, 12\)"),
    (lambda a: {**a, "states": np.asfortranarray(a["states"])}, "states must be a writeable C-contiguous"),
    (lambda a: {**a, "stop": 10**6}, "must lie within the"),
    (lambda a: {**a, "kept": np.empty((3, 1, a["states"].shape[1]))}, r"kept must have shape \(3, 2, "),
    (lambda a: {**a, "references": (a["references"][0][:1], *a["references"][1:])},
     "qd_ref must have shape"),
    (lambda a: {**a, "model": [a["model"]] * 2}, "one model or 3 models"),
    (lambda a: {**a, "model": [a["model"], a["model"], mujoco.MjModel.from_xml_string(native._BINDINGS_CHECK_MODEL)]},
     "of the sizes of its MjData"),
    (lambda a: {**a, "references": (np.stack([a["references"][0]] * 2, axis=1), *a["references"][1:])},
     r"q_ref must have shape \(20, 3, 6\)"),
])
def test_the_loop_refuses_bad_arrays_before_compiled_code(change, says):
    with Episode(preset="hardware", duration=0.02) as episode:
        servo, group, references = _loop_arguments(episode)
        arguments = {"model": servo.model, "data": group.data, "law": group.law, "states": group.state,
                     "controls": group.controls, "start": 0, "stop": 2, "kept": None, "references": references,
                     "integrator": episode.options.integrator}
        native.servo_steps(**arguments)   # the unchanged arguments run
        with pytest.raises(ValueError, match=says):
            native.servo_steps(**change(arguments))


def test_one_pool_of_stepping_threads_per_episode_closed_with_it(monkeypatch):
    made = []

    class CountedPool(hardware.ThreadPoolExecutor):
        def __init__(self, *args, **kwargs):
            made.append(kwargs.get("max_workers"))
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(hardware, "ThreadPoolExecutor", CountedPool)
    before = threading.active_count()
    gains = np.tile(untuned_gains(), (4, 1))
    episode = Episode(preset="hardware", duration=0.02)
    for _ in range(5):
        episode.run(gains, nthread=2)
    assert made == [2], "one pool for five runs on two threads"
    assert threading.active_count() <= before + 2
    episode.run(gains, nthread=3)
    episode.run(gains, nthread=1)
    assert made == [2, 3], "a new thread count replaces the pool; one thread needs none"
    assert threading.active_count() <= before + 3
    episode.close()
    assert threading.active_count() == before
