"""AsyncPerception: frames captured in the tick, fusion and inference on a worker thread,
results applied as state at a fixed simulated latency (or when ready, in real time)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageDepth32F
from test_perception_scenes import INTRINSICS, WORKSPACE, render_scene, sphere_scene

from miscgrasp_drake.perception.tsdf import fuse_views
from miscgrasp_drake.systems.async_perception import AsyncPerception
from miscgrasp_drake.systems.async_worker import AsyncWorker
from miscgrasp_drake.systems.grasp_inference import GraspDetections
from miscgrasp_drake.systems.tsdf_fusion import (
    IDLE,
    INTEGRATE,
    PROCESS,
    RESET,
    camera_info_from_intrinsics,
)


class SlowDetect:
    """A planner stand-in that takes ``seconds`` of wall time and records its thread."""

    def __init__(self, seconds: float):
        self.seconds, self.threads = seconds, []

    def __call__(self, tsdf):
        self.threads.append(threading.current_thread().name)
        time.sleep(self.seconds)
        return GraspDetections([], None, self.seconds)


def _fix_views(dut, context, depth, X, info):
    image = ImageDepth32F(depth.shape[1], depth.shape[0])
    image.mutable_data[:, :, 0] = depth
    dut.GetInputPort("depth_image_0").FixValue(context, AbstractValue.Make(image))
    dut.GetInputPort("X_WC_0").FixValue(context, AbstractValue.Make(RigidTransform(X)))
    dut.GetInputPort("camera_info_0").FixValue(context, AbstractValue.Make(info))


def _scan(dut, sim, depths, poses, info, t=0.0):
    """RESET, then INTEGRATE view by view (IDLE between), then PROCESS; returns the time."""
    ctx = sim.get_mutable_context()
    command = dut.GetInputPort("command")
    steps = [(None, RESET)]
    for depth, X in zip(depths, poses, strict=True):
        steps += [((depth, X), INTEGRATE), (None, IDLE)]
    steps.append((None, PROCESS))
    for view, value in steps:
        if view is not None:
            _fix_views(dut, ctx, *view, info)
        command.FixValue(ctx, [value])
        t += 0.05
        sim.AdvanceTo(t)
    return t


@pytest.fixture(scope="module")
def views():
    depths, poses = render_scene(sphere_scene(), n_views=3)
    return depths, poses, camera_info_from_intrinsics(INTRINSICS)


def test_result_enters_at_the_fixed_latency_whatever_the_worker_takes(views):
    depths, poses, info = views
    detect = SlowDetect(0.3)
    dut = AsyncPerception(num_cameras=1, workspace=WORKSPACE, detect=detect, backend="torch",
                          device="cpu", latency=1.0)
    sim = Simulator(dut)
    ctx = sim.get_mutable_context()
    t_request = _scan(dut, sim, depths, poses, info)
    s = dut.state(ctx)
    assert s.scan == 1 and len(s.frames) == 3 and s.job != 0
    assert dut.GetOutputPort("grasps").Eval(ctx).scan == 0  # nothing applied yet
    sim.AdvanceTo(t_request + 0.9)  # runs ahead of the worker in wall time: no result yet
    assert dut.GetOutputPort("status").Eval(ctx)[2] == 1.0
    sim.AdvanceTo(t_request + 1.05)  # the update at the latency waits for the worker
    assert dut.GetOutputPort("grasps").Eval(ctx).scan == 1
    assert dut.GetOutputPort("status").Eval(ctx).tolist() == [1, 3, 0, 1]
    assert detect.threads and all(n.startswith("perception") for n in detect.threads)
    # The same TSDF as fusing the three views directly.
    ref = fuse_views(depths, INTRINSICS, poses, backend="torch", workspace=WORKSPACE)
    np.testing.assert_allclose(dut.GetOutputPort("tsdf").Eval(ctx), ref.grid(), atol=1e-6)
    assert dut.GetOutputPort("point_cloud").Eval(ctx).size() == len(ref.point_cloud()[0])
    dut.close()


def test_real_time_mode_applies_when_done_and_never_waits(views):
    depths, poses, info = views
    detect = SlowDetect(0.4)
    dut = AsyncPerception(num_cameras=1, workspace=WORKSPACE, detect=detect, backend="torch",
                          device="cpu", latency=None)
    sim = Simulator(dut)
    ctx = sim.get_mutable_context()
    t = _scan(dut, sim, depths[:1], poses[:1], info)
    start = time.perf_counter()
    sim.AdvanceTo(t + 5.0)  # 100 updates: none of them blocks on the 0.4 s job
    assert time.perf_counter() - start < 0.3
    assert dut.GetOutputPort("grasps").Eval(ctx).scan == 0
    while dut.GetOutputPort("grasps").Eval(ctx).scan != 1:
        assert time.perf_counter() - start < 10.0
        t += 0.05
        sim.AdvanceTo(t + 5.0)
    dut.close()


def test_a_failed_job_raises_in_the_update_that_applies_it(views):
    depths, poses, info = views

    def broken(tsdf):
        raise ValueError("planner exploded")

    dut = AsyncPerception(num_cameras=1, workspace=WORKSPACE, detect=broken, backend="torch",
                          device="cpu", latency=0.2)
    sim = Simulator(dut)
    t = _scan(dut, sim, depths[:1], poses[:1], info)
    with pytest.raises(ValueError, match="planner exploded"):
        sim.AdvanceTo(t + 0.3)
    dut.close()


def test_worker_keeps_a_bounded_number_of_results():
    worker = AsyncWorker(keep=2)
    jobs = [worker.submit(lambda k=k: k * k) for k in range(4)]
    assert worker.result(jobs[-1], timeout=5) == 9 and worker.result(jobs[-2]) == 4
    with pytest.raises(KeyError, match="no job"):
        worker.done(jobs[0])
    worker.close()


def _fix_without_info(dut, context, depth, X):
    image = ImageDepth32F(depth.shape[1], depth.shape[0])
    image.mutable_data[:, :, 0] = depth
    dut.GetInputPort("depth_image_0").FixValue(context, AbstractValue.Make(image))
    dut.GetInputPort("X_WC_0").FixValue(context, AbstractValue.Make(RigidTransform(X)))


def test_an_unconnected_camera_info_falls_back_to_the_constructor_intrinsics(views):
    depths, poses, info = views
    dut = AsyncPerception(num_cameras=1, workspace=WORKSPACE, detect=SlowDetect(0.0),
                          backend="torch", device="cpu", latency=0.1, camera_infos=[info])
    sim = Simulator(dut)
    ctx = sim.get_mutable_context()
    command = dut.GetInputPort("command")
    t = 0.0
    for view, value in [(None, RESET), (0, INTEGRATE), (None, PROCESS)]:
        if view is not None:
            _fix_without_info(dut, ctx, depths[view], poses[view])
        command.FixValue(ctx, [value])
        t += 0.05
        sim.AdvanceTo(t)
    sim.AdvanceTo(t + 0.2)
    assert dut.GetOutputPort("grasps").Eval(ctx).scan == 1
    ref = fuse_views(depths[:1], INTRINSICS, poses[:1], backend="torch", workspace=WORKSPACE)
    np.testing.assert_allclose(dut.GetOutputPort("tsdf").Eval(ctx), ref.grid(), atol=1e-6)
    dut.close()


def test_no_camera_info_at_all_is_named(views):
    depths, poses, _ = views
    dut = AsyncPerception(num_cameras=1, workspace=WORKSPACE, detect=SlowDetect(0.0),
                          backend="torch", device="cpu", latency=0.1)
    sim = Simulator(dut)
    ctx = sim.get_mutable_context()
    _fix_without_info(dut, ctx, depths[0], poses[0])
    dut.GetInputPort("command").FixValue(ctx, [RESET])
    sim.AdvanceTo(0.05)
    dut.GetInputPort("command").FixValue(ctx, [INTEGRATE])
    with pytest.raises(RuntimeError, match="camera_info_0 is not connected"):
        sim.AdvanceTo(0.1)
    dut.close()
    with pytest.raises(ValueError, match="camera_infos has 2 entries"):
        AsyncPerception(num_cameras=1, workspace=WORKSPACE, detect=SlowDetect(0.0),
                        camera_infos=[views[2], views[2]])


def test_a_worker_process_gives_the_thread_s_result_and_leaves_the_tick_free(views):
    """The hardware setting (``worker: process``): the same TSDF and grasps as the thread
    worker, computed in a child process (so the fusion cannot hold this interpreter's lock)."""
    import os

    from miscgrasp_drake.planning import TopDownPlanner
    from miscgrasp_drake.systems.grasp_inference import Detector

    depths, poses, info = views
    results = {}
    for worker in ("thread", "process"):
        detect = Detector(TopDownPlanner(), WORKSPACE)
        dut = AsyncPerception(num_cameras=1, workspace=WORKSPACE, detect=detect,
                              backend="open3d", latency=30.0, worker=worker)
        assert dut.worker == worker
        sim = Simulator(dut)
        ctx = sim.get_mutable_context()
        t = _scan(dut, sim, depths, poses, info)
        sim.AdvanceTo(t + 30.0)  # the update at the latency waits for the child if needed
        grasps = dut.GetOutputPort("grasps").Eval(ctx)
        assert grasps.scan == 1
        results[worker] = (dut.GetOutputPort("tsdf").Eval(ctx).copy(),
                           [g.position for g in grasps.grasps])
        if worker == "process":
            pid = dut._worker.submit(os.getpid)
            assert dut._worker.result(pid, timeout=30) != os.getpid()
        dut.close()
    np.testing.assert_array_equal(results["thread"][0], results["process"][0])
    assert len(results["thread"][1]) == len(results["process"][1]) > 0
    np.testing.assert_allclose(results["thread"][1], results["process"][1])
    with pytest.raises(ValueError, match="worker must be"):
        AsyncPerception(num_cameras=1, workspace=WORKSPACE, detect=detect, worker="fork")


def test_the_state_s_clones_share_its_read_only_frames_and_result(views):
    """Drake clones every abstract state before each unrestricted update (125 Hz on the
    cell): the scan's frames must not be deep-copied each time, nor changed through a port."""
    import copy

    depths, poses, info = views
    dut = AsyncPerception(num_cameras=1, workspace=WORKSPACE, detect=SlowDetect(0.0),
                          backend="torch", device="cpu", latency=0.2)
    sim = Simulator(dut)
    ctx = sim.get_mutable_context()
    t = _scan(dut, sim, depths, poses, info)
    sim.AdvanceTo(t + 0.3)
    s = dut.state(ctx)
    assert s.result is not None and len(s.frames) == 3
    clone = ctx.Clone()
    assert dut.state(clone) is s and copy.deepcopy(s) is s
    assert not s.frames[0].depth.flags.writeable and not s.frames[0].X_WC.flags.writeable
    tsdf = dut.GetOutputPort("tsdf").Eval(ctx)
    with pytest.raises(ValueError, match="read-only"):
        tsdf[0, 0, 0] = 1.0
    dut.close()
