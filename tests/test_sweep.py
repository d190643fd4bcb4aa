"""Sweeps on Dask (issue 14): bit-for-bit against serial compiled runs, fault tolerance, resumption,
and the specification errors raised before anything is submitted.

One LocalCluster of two worker processes serves the whole module (it starts in seconds); the runs are
short (0.3 s of the paper's manoeuvre), a few dozen in all.
"""
from __future__ import annotations

import os
import signal
import sys
import time
from dataclasses import replace

import numpy as np
import pytest

import flexarm
from conftest import BUILD_DIR
from flexarm import ModeCounts
from flexarm.experiment import PEAKS
from flexarm.sweep import BangBang, Normal, PDMove, SweepError, Uniform, local_cluster, sweep

distributed = pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

pytestmark = pytest.mark.compiles

T_FINAL = 0.3
SWITCHES = ((0.1, 0.2), (0.12, 0.25))
OPTIONS = {"output_rate": 200.0, "rtol": 1e-7}


@pytest.fixture(scope="module")
def client():
    """The LocalCluster a sweep starts by default, with two single-threaded worker processes, for the
    module."""
    with local_cluster(2) as cluster, distributed.Client(cluster) as c:
        yield c


@pytest.fixture(scope="module")
def arm(paper_arm, built_model):
    built_model(paper_arm)          # build once, into the shared test cache
    return paper_arm


def run_sweep(arm, **arguments):
    settings = {"grid": {"payload.mass": [0.0, 0.05, 0.1], "joints[1].viscous_friction": [0.0, 0.02],
                         "torque.peaks[2]": [0.1, 0.12]},
                "outputs": ("peak_tip_deflection", "residual_vibration", "rms_torque", "trajectory"),
                "residual_after": 0.2, "chunk_size": 3,
                "build_dir": BUILD_DIR, **OPTIONS, **arguments}
    return sweep(arm, BangBang(PEAKS, SWITCHES), T_FINAL, **settings)


def serial(arm, payload, friction, peak2):
    """One run done alone: its own build (friction 0 or not is structural), flexarm.simulate with the
    compiled integrator."""
    links = (*arm.links[:-1], replace(arm.links[-1], tip_mass=payload))
    joints = (replace(arm.joints[0], viscous_friction=friction), *arm.joints[1:])
    robot = replace(arm, links=links, joints=joints)
    model = flexarm.build(robot, build_dir=BUILD_DIR)
    torque = flexarm.bang_bang((PEAKS[0], peak2), SWITCHES)
    return flexarm.simulate(model, torque, T_FINAL, integrator="compiled", **OPTIONS)


def assert_matches_serial(arm, table):
    """Every row equals its serial run bit for bit: trajectories, peak deflection, residual vibration
    (t >= 0.2 s), RMS torque."""
    assert list(table["run"]) == list(range(12))
    assert table["error"].isna().all()
    for row in table.itertuples(index=False):
        values = row._asdict()
        result = serial(arm, row[2], row[3], row[4])
        assert np.array_equal(values["traj_t"], result.t)
        for k, name in enumerate(result.coordinates):
            assert np.array_equal(values[f"traj_{name}"], result.x[:, k])
            assert np.array_equal(values[f"traj_{name}_dot"], result.xd[:, k])
        assert np.array_equal(values["traj_tau2"], result.tau[:, 1])
        deflection = np.abs(result.x[:, [5, 6, 7]].sum(axis=1)).max()   # link 2: d2_y1 + d2_y2 + d2_y3
        assert values["peak_tip_deflection_2"] == deflection
        late = result.t >= 0.2
        assert values["residual_vibration_1"] == np.abs(result.x[late][:, [1, 2, 3]].sum(axis=1)).max()
        assert values["rms_torque_1"] == np.sqrt(np.mean(result.tau[:, 0] ** 2))


def test_two_worker_cluster_is_bit_identical_to_serial_runs(arm, client):
    table = run_sweep(arm, scheduler=client)
    assert list(table.columns[:5]) == ["run", "chunk", "payload.mass", "joints[1].viscous_friction",
                                       "torque.peaks[2]"]
    assert sorted(set(table["chunk"])) == [0, 1, 2, 3]
    assert table.groupby("chunk")["joints[1].viscous_friction"].nunique().eq(1).all()  # one structure each
    assert_matches_serial(arm, table)


def _worker_settings():
    import dask
    return os.environ.get("MALLOC_TRIM_THRESHOLD_"), dask.config.get("distributed.worker.profile.enabled")


def test_default_cluster_leaves_out_malloc_trim_and_the_profiler(client):
    """The workers of local_cluster run without Dask's MALLOC_TRIM_THRESHOLD_ (it makes every large
    NumPy temporary a fresh mmap: 60 times the page faults per run) and without the profiler."""
    assert set(client.run(_worker_settings).values()) == {(None, False)}


def test_local_threads_give_the_same_results(arm, client):
    on_threads = run_sweep(arm, scheduler="threads", workers=2)
    on_cluster = run_sweep(arm, scheduler=client)
    for name in on_cluster.columns:
        assert all(np.array_equal(a, b) or (a is None and b is None)
                   for a, b in zip(on_threads[name], on_cluster[name])), name


def test_without_dask_the_default_runs_on_local_threads(arm, monkeypatch):
    monkeypatch.setattr(sys.modules["flexarm.sweep"], "_has_distributed", lambda: False)  # the module
    lines = []
    table = sweep(arm, BangBang(PEAKS, SWITCHES), T_FINAL, grid={"payload.mass": [0.0, 0.1]},
                  build_dir=BUILD_DIR, progress=lines.append, workers=2, **OPTIONS)
    assert "dask.distributed is not installed: running on local threads" in lines
    for row in table.itertuples():
        result = serial(arm, row[3], 0.0, PEAKS[1])
        assert row.peak_tip_deflection_1 == np.abs(result.x[:, [1, 2, 3]].sum(axis=1)).max()


def test_interrupted_sweep_resumes_without_recomputing(arm, client, tmp_path):
    class Interrupted(Exception):
        pass

    def stop_after_two(index, written=[]):
        written.append(index)
        if len(written) == 2:
            raise Interrupted
    with pytest.raises(Interrupted):
        run_sweep(arm, scheduler=client, out=tmp_path, on_chunk=stop_after_two)
    finished = sorted(int(p.stem.split("-")[1]) for p in tmp_path.glob("chunk-*.parquet"))
    assert len(finished) == 2
    stamps = {p.name: p.stat().st_mtime_ns for p in tmp_path.glob("chunk-*.parquet")}
    computed = []
    table = run_sweep(arm, scheduler=client, out=tmp_path, on_chunk=computed.append)
    assert sorted(computed + finished) == [0, 1, 2, 3]
    assert not set(computed) & set(finished)
    assert all(tmp_path.joinpath(name).stat().st_mtime_ns == stamp for name, stamp in stamps.items())
    assert_matches_serial(arm, table)
    with pytest.raises(SweepError, match="holds the results of another sweep"):
        run_sweep(arm, scheduler=client, out=tmp_path, chunk_size=4)


def test_failed_run_records_its_message(arm, client):
    table = sweep(arm, BangBang(PEAKS, SWITCHES), T_FINAL, grid={"payload.mass": [0.0, 0.1]},
                  build_dir=BUILD_DIR, scheduler=client, output_rate=200.0, max_steps=20)
    assert table["error"].str.contains(r"SimulationError: .*max_steps = 20 steps did not reach").all()
    assert table["peak_tip_deflection_1"].isna().all()


def test_pd_gains_and_initial_states_are_variables(arm, client):
    move = PDMove(kp=(10.0, 2.5), kd=(2.0, 0.5), target=(0.3, 0.2), duration=0.2)
    table = sweep(arm, move, T_FINAL, grid={"torque.kp[1]": [8.0, 12.0], "x0.q2": [0.0, 0.05]},
                  outputs=("settling_time", "final_angle"), band=0.01, build_dir=BUILD_DIR,
                  scheduler=client, **OPTIONS)
    model = flexarm.build(arm, build_dir=BUILD_DIR)
    for row in table.itertuples(index=False):
        controller = flexarm.control.pd(model, (row[2], 2.5), (2.0, 0.5),
                                        flexarm.control.quintic((0.0, 0.0), (0.3, 0.2), 0.2))
        x0 = np.zeros(model.ndof)
        x0[model.coordinates.index("q2")] = row[3]
        result = flexarm.simulate(model, controller, T_FINAL, x0=x0, integrator="compiled", **OPTIONS)
        assert row.final_q2 == result.q[-1, 1]
        assert row.settling_time_1 == flexarm.control.settling_time(result.t, result.q[:, 0] - 0.3, 0.01)


def test_a_mode_count_sweep_starts_each_structure_at_rest():
    """A sweep over a mode count used to be refused ('give no initial state ...') although none was
    given: the rest start had the base structure's size. Each run now equals the compiled run of its
    own build bit for bit; a given x0 is still refused there."""
    robot, torque = flexarm.default_arm(1, 0), BangBang((0.1,), ((0.05, 0.1),))
    settings = dict(build_dir=BUILD_DIR, scheduler="threads", outputs=("final_angle",), **OPTIONS)
    table = sweep(robot, torque, 0.15, grid={"links[1].modes.y": [0, 1]}, **settings)
    assert table["error"].isna().all()
    for count, final in zip(table["links[1].modes.y"], table["final_q1"]):
        arm = replace(robot, links=(replace(robot.links[0], modes=ModeCounts(y=count)),))
        alone = flexarm.simulate(flexarm.build(arm, build_dir=BUILD_DIR), flexarm.bang_bang((0.1,), ((0.05, 0.1),)),
                                 0.15, integrator="compiled", **OPTIONS)
        assert final == alone.q[-1, 0]
    with pytest.raises(SweepError, match="a structural variable changed the coordinates; give no initial state"):
        sweep(robot, torque, 0.15, grid={"links[1].modes.y": [0, 1]}, x0=[0.1], **settings)


def test_the_order_of_variables_that_need_each_other_does_not_matter():
    """A gear ratio (or a joint spring) swept before the rotor it needs was refused on the base robot's
    zero rotor, the variables being replaced one at a time in their order."""
    from flexarm.sweep import _apply
    robot, start = flexarm.default_arm(1, 0), np.zeros(2)
    case = {"joints[1].gear_ratio": 20.0, "joints[1].joint_stiffness": 30.0, "joints[1].rotor_inertia": 1e-5}
    joint = _apply(case, robot, None, start, ["q1"])[0].joints[0]
    assert (joint.gear_ratio, joint.joint_stiffness, joint.rotor_inertia) == (20.0, 30.0, 1e-5)
    with pytest.raises(SweepError, match=r"^'joints\[1\].gear_ratio' = 20.0: Joint: gear_ratio: a gear ratio"):
        _apply({"joints[1].gear_ratio": 20.0}, robot, None, start, ["q1"])


BAD = [
    ({"grid": {"links[2].section.mas_per_length": [0.2]}},
     r"'links\[2\].section.mas_per_length': Section has no field 'mas_per_length' \(fields: E, G"),
    ({"grid": {"links[3].tip_mass": [0.2]}}, r"index \[3\] is out of range: numbered from 1 to 2"),
    ({"grid": {"payload.mass": [0.1, -1.0]}},
     r"'payload.mass' = -1.0: Link: tip_mass: must be a non-negative number, got -1.0"),
    ({"grid": {"payload.mass": []}}, r"grid\['payload.mass'\] is empty: give at least one value"),
    ({"grid": {"x0.q1": [0.1, float("nan")]}}, r"grid\['x0.q1'\]: values must be finite, got nan"),
    ({"grid": {}}, "the sweep is empty: give a grid or random variables"),
    ({"grid": {"links[2].motor_mass": [0.3]}}, "the last link \\(link 2\\) carries no motor"),
    ({"grid": {"x0.q7": [0.1]}}, r"'x0.q7': x0.<coordinate> with a coordinate of q1, d1_y1"),
    ({"grid": {"torque.peaks[3]": [0.1]}}, r"index \[3\] is out of range: numbered from 1 to 2"),
    ({"random": {"links[1].motor_mass": Normal(0.0, 0.5)}, "n_samples": 20, "seed": 1},
     r"'links\[1\].motor_mass' = -\d.*: Link: tip_mass: must be a non-negative number"),
    ({"random": {"payload.mass": Uniform(0.2, 0.1)}, "n_samples": 4}, r"low must be < high"),
    ({"grid": {"payload.mass": [0.1]}, "outputs": ("peak",)}, r"outputs: unknown \['peak'\]"),
    ({"grid": {"payload.mass": [0.1]}, "outputs": ("residual_vibration",)}, "needs residual_after"),
    ({"grid": {"payload.mass": [0.1]}, "outputs": ("residual_vibration",), "residual_after": 1.0},
     r"residual_after: must be a time in \[0, t_final = 0.3\] s, got 1.0"),       # all NaN before
    ({"grid": {"payload.mass": [0.1]}, "rtoll": 1e-6},          # a TypeError of check_options() before
     r"unknown option 'rtoll': the integration options are method, t_eval, output_rate, rtol, atol"),
    ({"grid": {"payload.mass": [0.1]}, "outputs": ("residual_vibration",), "residual_after": -0.1},
     r"residual_after: must be a time in \[0, t_final = 0.3\] s, got -0.1"),
]


@pytest.mark.parametrize("arguments, message", BAD)
def test_bad_specification_fails_before_submission(arm, client, arguments, message):
    with pytest.raises(SweepError, match=message):
        sweep(arm, BangBang(PEAKS, SWITCHES), T_FINAL, build_dir=BUILD_DIR, scheduler=client,
              **{"outputs": ("peak_tip_deflection",), **arguments})
    assert not client.futures     # nothing was submitted


def test_a_table_has_no_fields_to_sweep(arm, client):
    with pytest.raises(SweepError, match="a TorqueTable has no fields to sweep"):
        sweep(arm, flexarm.bang_bang(PEAKS, SWITCHES), T_FINAL, grid={"torque.peaks[1]": [0.4]},
              build_dir=BUILD_DIR, scheduler=client)


def test_killed_worker_loses_nothing(arm, client):
    """Kill a worker process after the first chunk: its tasks are rerun, the results complete."""
    killed = {}

    def kill_a_busy_worker(index):
        if killed:
            return
        busy = {w: keys for w, keys in client.processing().items() if keys}
        address, keys = next(iter(busy.items()))
        pid = client.run(os.getpid, workers=[address])[address]
        killed.update(pid=pid, keys=keys)
        os.kill(pid, signal.SIGKILL)
    table = run_sweep(arm, scheduler=client, chunk_size=1, on_chunk=kill_a_busy_worker)
    assert killed["keys"], "the killed worker was running a task"
    assert_matches_serial(arm, table)
    wait_for_restart(client, killed["pid"])


RESTART_DEADLINE = 900.0
"""Seconds a nanny may take to restart a killed worker, a safety net against a hang only: the restart
takes seconds on an idle machine but took over 60 s at load 26 (a fixed 60 s wait flaked); the wait
ends as soon as the worker is back, and fails at once when its nanny gives up."""


def wait_for_restart(client, killed_pid):
    """Wait until the cluster has its two workers again, none of them the killed process, failing as
    soon as a nanny stops restarting (closed or failed) or after :data:`RESTART_DEADLINE`."""
    from distributed.core import Status
    deadline = time.monotonic() + RESTART_DEADLINE
    while True:
        nannies = {name: nanny.status for name, nanny in client.cluster.workers.items()}
        assert all(status in (Status.running, Status.starting) for status in nannies.values()), \
            f"a nanny stopped restarting its worker: {nannies}"
        pids = client.run(os.getpid)
        if len(pids) == 2 and killed_pid not in pids.values():
            return
        assert time.monotonic() < deadline, f"no restarted worker after {RESTART_DEADLINE} s: {pids}"
        time.sleep(0.5)


SPEC = """
robot = "paper"
t_final = 0.3
outputs = ["peak_tip_deflection", "rms_torque"]
output_rate = 200.0
rtol = 1e-7
n_samples = 2
seed = 3

[torque]
kind = "bang-bang"
peaks = [0.5, 0.1]
switch_times = [[0.1, 0.2], [0.12, 0.25]]

[random]
"payload.mass" = { distribution = "uniform", low = 0.0, high = 0.2 }
"""


def test_sim_arm_sweep_runs_a_specification_file(tmp_path, capsys):
    from flexarm.experiment import paper_robot
    from flexarm.sim_cli import main

    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--scheduler", "threads", "--out", str(out),
                 "--build-dir", str(BUILD_DIR)]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith("2 runs in ") and "0 failed" in printed
    payloads = np.random.default_rng(3).uniform(0.0, 0.2, 2)
    direct = sweep(paper_robot(), BangBang(PEAKS, SWITCHES), T_FINAL, random={"payload.mass": Uniform(0.0, 0.2)},
                   n_samples=2, seed=3, outputs=("peak_tip_deflection", "rms_torque"), scheduler="threads",
                   build_dir=BUILD_DIR, **OPTIONS)
    assert list(direct["payload.mass"]) == list(payloads)
    assert f"| peak_tip_deflection_2 | {direct['peak_tip_deflection_2'].mean():.6g} |" in printed
    assert sorted(p.name for p in out.iterdir()) == ["chunk-000000.parquet", "sweep.json"]


@pytest.mark.parametrize("change, message", [
    (("n_samples = 2", "samples = 2"), r"unknown keys \['samples'\]"),
    (('kind = "bang-bang"', 'kind = "bang"'), "torque.kind: expected one of bang-bang, pd-move"),
    (('distribution = "uniform"', 'distribution = "beta"'),
     r"random.'payload.mass': distribution must be one of uniform, normal, loguniform"),
    (("peaks = [0.5, 0.1]", "peak = [0.5, 0.1]"), "torque: .*unexpected keyword argument 'peak'"),
])
def test_bad_specification_file_names_the_key(tmp_path, change, message):
    from flexarm.sweep_spec import read_spec

    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.replace(*change))
    with pytest.raises(SweepError, match=message):
        read_spec(spec)


@pytest.mark.parametrize("argv, message", [
    (["sweep"], "sweep needs the specification file: sim-arm sweep SPEC.toml"),
    (["sweep", "spec.toml", "--rtol", "1e-6"], "sweep: the specification file gives the robot, the torques "
                                               "and the options; --rtol do not apply"),
    (["run", "--workers", "2"], "SPEC.toml, --scheduler and --workers apply only to 'sim-arm sweep'"),
])
def test_sim_arm_sweep_rejects_other_options(argv, message, capsys):
    from flexarm.sim_cli import main

    with pytest.raises(SystemExit):
        main(argv)
    assert message in capsys.readouterr().err
