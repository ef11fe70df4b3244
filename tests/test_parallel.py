"""--jobs N for render and export, and the worker pool under them: several processes give
the same bytes as one (PNG frames, OBJ files, .npz arrays) and the same number of video
frames; a worker that dies loses only its task; errors and Ctrl-C stop the workers and
leave no partial output. Small pictures and few frames: the machine has two cores."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

from skincli import parallel
from skincli.cli import main
from skincli.parallel import WorkerPool, choose_jobs, frame_parts, ordered
from tests.conftest import ARM, ROOT
from tests.helpers import plan_for, processes_with_env

TWIST = ROOT / "assets" / "twist"


def run(*args) -> int:
    return main(["-q", *map(str, args)])


def file_bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def video_frames(path: Path) -> np.ndarray:
    import imageio.v3 as iio

    return np.stack(list(iio.imiter(path)))


# ----------------------------------------------------------------------------------------
# The pure parts


@pytest.mark.parametrize("count, step, jobs", [(1, 32, 2), (31, 32, 2), (241, 32, 2), (241, 32, 8),
                                               (1000, 61, 3), (5, 1, 2)])
def test_frame_parts_cover_the_frames_in_multiples_of_the_step(count, step, jobs):
    parts = frame_parts(count, step, jobs)
    covered = np.concatenate([np.arange(p.start, p.stop) for p in parts])
    np.testing.assert_array_equal(covered, np.arange(count))
    assert all((p.stop - p.start) % step == 0 for p in parts[:-1])
    assert len(parts) <= max(4 * jobs, 1) + 1


@pytest.mark.parametrize("method", ["lbs", "dqs"])
@pytest.mark.parametrize("frames_in_all", [1, 1000])  # the deformer's numpy path; compiled
def test_a_frame_is_the_same_bytes_whichever_batch_it_is_posed_in(method, frames_in_all):
    """Workers render parts that are not the chunks one process poses at once: every
    frame must come out the same whether posed alone, in odd batches or all together."""
    from skincli import load
    from skincli.frames import Poser, Posing

    rig = load(TWIST)
    poser = Poser(rig, Posing("twist", method=method), frames_in_all)
    times = np.linspace(0.0, rig.clip("twist").duration, 37)
    together = poser.frames(times)
    for size in (1, 5, 8):
        for start in range(0, len(times), size):
            batch = poser.frames(times[start:start + size])
            for name in ("positions", "normals", "joints"):
                np.testing.assert_array_equal(getattr(batch, name),
                                              getattr(together, name)[start:start + size])


def test_render_parts_are_short_cover_the_frames_and_give_each_process_several():
    for count, size, jobs in [(241, (640, 480), 2), (20, (640, 480), 2), (1, (64, 48), 2),
                              (5000, (3840, 2160), 2), (97, (64, 48), 2)]:
        parts = parallel.render_parts(count, size, jobs)
        covered = np.concatenate([np.arange(p.start, p.stop) for p in parts])
        np.testing.assert_array_equal(covered, np.arange(count))
        longest = max(p.stop - p.start for p in parts)
        assert longest * 3 * size[0] * size[1] <= max(parallel.PART_BYTES, 3 * size[0] * size[1])
        assert len(parts) >= min(count, 4 * jobs)
    assert [p.stop - p.start for p in parallel.render_parts(241, (640, 480), 2)][:2] == [8, 8]


def test_auto_uses_one_process_for_short_work_and_explicit_counts_are_capped():
    assert choose_jobs("auto", parts=10, estimated_seconds=0.5) == 1
    assert choose_jobs("auto", parts=10, estimated_seconds=60) == min(parallel.available_cores(), 10)
    assert choose_jobs(4, parts=3, estimated_seconds=0.1) == 3
    assert choose_jobs(2, parts=1, estimated_seconds=60) == 1


def test_auto_renders_long_clips_with_a_worker_per_core(arm_rig):
    from skincli.render import Style

    poser, _ = plan_for(arm_rig, [0.0], size=(640, 480), animation="bend")
    assert parallel.render_jobs("auto", poser, 2000, (640, 480), Style()) == parallel.available_cores()
    assert parallel.render_jobs("auto", poser, 20, (640, 480), Style()) == 1
    assert parallel.render_jobs(2, poser, 20, (640, 480), Style()) == 2
    assert parallel.render_jobs(2, poser, 1, (640, 480), Style()) == 1  # one frame: one part


def test_bad_jobs_values_are_usage_errors(tmp_path, capsys):
    for value in ("0", "-2", "many"):
        assert run("render", ARM, "--jobs", value, "-o", tmp_path / "x.mp4") == 2
        assert "--jobs" in capsys.readouterr().err


# ----------------------------------------------------------------------------------------
# The pool (task functions live in tests/parallel_tasks.py so spawned workers import them)


def test_pool_runs_tasks_and_reports_errors_as_data():
    from tests import parallel_tasks

    with WorkerPool(2, parallel_tasks.setup, (10,)) as pool:
        pool.submit("a", parallel_tasks.add, 5)
        pool.submit("b", parallel_tasks.fail, "no luck")
        outcomes = {}
        while len(outcomes) < 2:
            outcomes.update({o.tag: o for o in pool.wait(1.0)})
    assert outcomes["a"].status == "done" and outcomes["a"].value == (15, outcomes["a"].value[1])
    assert outcomes["a"].value[1] != os.getpid()  # ran in another process
    error = outcomes["b"].value
    assert outcomes["b"].status == "error" and error.kind == "ValueError" and error.message == "no luck"
    assert "parallel_tasks.py" in error.trace


def test_a_worker_forked_with_numba_loaded_can_still_compile(tmp_path):
    """The fork server preloads numba; a worker given its share of threads
    (NUMBA_NUM_THREADS) must still compile a kernel, as it does when the disk cache is
    cold (numba re-reads the variable then and refused the changed value)."""
    script = ("from skincli import parallel\n"
              "from tests import parallel_tasks\n"
              "if __name__ == '__main__':\n"
              "    parallel.prepare_render_workers('osmesa')\n"
              "    with parallel.WorkerPool(2, parallel_tasks.setup, (0,),\n"
              "                             parallel.worker_environment(2)) as pool:\n"
              "        pool.submit('a', parallel_tasks.compile_kernel, 41)\n"
              "        outcomes = []\n"
              "        while not outcomes:\n"
              "            outcomes = pool.wait(1.0)\n"
              "    print(outcomes[0].status, outcomes[0].value)\n")
    path = tmp_path / "compile_in_worker.py"
    path.write_text(script)
    result = subprocess.run([sys.executable, str(path)], capture_output=True, text=True,
                            cwd=ROOT, timeout=300, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert result.returncode == 0, result.stderr
    status, value = result.stdout.split(maxsplit=1)
    assert status == "done", value
    assert value.startswith("(42, ")


def test_a_dead_worker_loses_only_its_task_and_is_replaced(tmp_path):
    from tests import parallel_tasks

    marker = tmp_path / "died"
    with WorkerPool(2, parallel_tasks.setup, (0,)) as pool:
        pool.submit("dies", parallel_tasks.exit_once, str(marker), 1)
        pool.submit("lives", parallel_tasks.add, 2)
        outcomes = {}
        while len(outcomes) < 2:
            outcomes.update({o.tag: o for o in pool.wait(1.0)})
        assert outcomes["dies"].status == "lost" and "died" in outcomes["dies"].value
        assert outcomes["lives"].status == "done"
        assert pool.replaced == 1 and pool.size == 2
        pool.submit("again", parallel_tasks.exit_once, str(marker), 1)  # marker exists: no exit
        (again,) = pool.wait(30)
    assert again.status == "done" and again.value == 1


def test_ordered_yields_in_order_and_retries_a_lost_task(tmp_path):
    from tests import parallel_tasks

    marker = tmp_path / "died"
    items = [(str(marker) if i == 3 else "", i) for i in range(8)]
    with WorkerPool(2, parallel_tasks.setup, (0,)) as pool:
        results = list(ordered(pool, parallel_tasks.slow_echo, items, window=3))
        assert pool.replaced == 1
    assert results == list(range(8)) and marker.exists()


def test_ordered_raises_a_task_error_in_the_caller():
    from tests import parallel_tasks

    with WorkerPool(2, parallel_tasks.setup, (0,)) as pool:
        with pytest.raises(parallel.WorkerError, match="ValueError: item 2"):
            list(ordered(pool, parallel_tasks.fail_at, range(6), window=2))


def test_workers_that_die_while_starting_end_in_an_error_not_a_hang():
    from tests import parallel_tasks

    with WorkerPool(2, parallel_tasks.setup_exits) as pool:
        with pytest.raises(parallel.WorkerError, match="died"):
            list(ordered(pool, parallel_tasks.add, range(4), window=2, retries=1))


# ----------------------------------------------------------------------------------------
# render --jobs


def test_the_scene_lists_meshes_and_lights_in_the_order_they_were_added(arm_rig):
    """pyrender keeps nodes in sets, ordered by memory address: the order transparent
    layers were drawn and lights summed, and so some pixels, changed between processes.
    The renderer's scene lists them in the order they were added, the same everywhere."""
    from skincli.render import renderer_for

    poser, plan = plan_for(arm_rig, np.linspace(0, 1, 2), size=(32, 24), backend="osmesa",
                           animation="bend", skeleton=True)
    with renderer_for(poser, plan) as renderer:
        scene = renderer.scene
        added = list(scene._added)
        meshes = [n for n in added if n in scene._mesh_nodes]
        lights = [n for n, _ in renderer._lights]
        assert list(scene.mesh_nodes) == meshes and len(meshes) == 3  # mesh, skeleton, shadow
        assert list(scene.light_nodes) == lights and len(lights) == 3


def test_separate_processes_draw_the_same_bytes(shared):
    """Four worker processes (each its own memory layout) render a BVH skeleton over the
    soft shadow, the case where the order once changed the pictures."""
    import skincli

    rig = skincli.load(shared / "fixtures" / "bvh" / "cmu_12_01_walk.bvh")
    _, plan = plan_for(rig, np.linspace(1.6, 1.7, 4), size=(64, 48), backend="osmesa",
                       mode="skeleton", keep=False)
    with WorkerPool(4, parallel._render_setup, (rig, plan)) as pool:
        for worker in range(4):
            pool.submit(worker, parallel._render_part, slice(0, 4))
        outcomes = []
        while len(outcomes) < 4:
            outcomes += pool.wait(30)
    assert all(o.status == "done" for o in outcomes)
    for other in outcomes[1:]:
        np.testing.assert_array_equal(outcomes[0].value[0], other.value[0])


@pytest.mark.slow
def test_png_frames_with_two_jobs_are_the_bytes_of_one(tmp_path):
    """The twist rig (1378 vertices) at 64x48: 97 frames, which one process poses in
    chunks of 32 and the workers in parts of 12 (compiled kernel or numpy alike)."""
    common = [TWIST, "-a", "twist", "--fps", "96", "--size", "64x48", "--skeleton"]
    assert run("render", *common, "--jobs", "1", "-o", f"{tmp_path}/one/") == 0
    assert run("render", *common, "--jobs", "2", "-o", f"{tmp_path}/two/") == 0
    one, two = file_bytes(tmp_path / "one"), file_bytes(tmp_path / "two")
    assert len(one) == 97 and one == two


@pytest.mark.slow
def test_mp4_with_two_jobs_has_the_frames_of_one(tmp_path):
    common = [ARM, "-a", "bend", "--fps", "80", "--size", "64x48"]
    assert run("render", *common, "--jobs", "1", "-o", tmp_path / "one.mp4") == 0
    assert run("render", *common, "--jobs", "2", "-o", tmp_path / "two.mp4") == 0
    one, two = video_frames(tmp_path / "one.mp4"), video_frames(tmp_path / "two.mp4")
    assert len(one) == len(two) == 81
    np.testing.assert_array_equal(one, two)  # same pictures in, same encoder settings


LEFT_RUNNING = """
import os, sys
sys.path.insert(0, {root!r})
from skincli.cli import main
from tests.helpers import processes_with_env
status = main(sys.argv[1:])
print(status, len(set(processes_with_env(os.environ["SKINCLI_TEST_TAG"])) - {{os.getpid()}}))
"""


@pytest.mark.parametrize("jobs, servers", [("auto", 0), ("2", 1)])
def test_a_fork_server_runs_only_for_a_render_that_uses_workers(tmp_path, jobs, servers):
    """auto keeps a short render in this process and starts no fork server, whose loading
    would take a core from it; an explicit --jobs 2 starts it before the rig is read (it
    lives until the command exits)."""
    tag = uuid.uuid4().hex
    command = [sys.executable, "-c", LEFT_RUNNING.format(root=str(ROOT)), "-q", "render", str(ARM),
               "-a", "bend", "--fps", "40", "--size", "32x24", "--jobs", jobs,
               "-o", str(tmp_path / "x.mp4")]
    result = subprocess.run(command, capture_output=True, text=True, timeout=120,
                            env={**os.environ, "PYOPENGL_PLATFORM": "osmesa", "SKINCLI_TEST_TAG": tag})
    status, running = map(int, result.stdout.split())
    assert status == 0, result.stderr
    assert min(running, 1) == servers


def test_render_progress_still_shows_with_jobs(tmp_path, capsys):
    assert main(["render", str(ARM), "-a", "bend", "--fps", "40", "--size", "32x24", "--jobs", "2",
                 "-o", str(tmp_path / "x.gif")]) == 0
    err = capsys.readouterr().err
    assert "41/41 frames" in err and "wrote" in err


def test_an_error_in_a_worker_stops_the_render_and_leaves_no_output(tmp_path, arm_rig):
    """Workers that cannot set up (an unknown GL backend): the worker's SkincliError is
    raised in the parent, and the writer leaves nothing."""
    from dataclasses import replace

    from skincli.errors import SkincliError
    from skincli.write import open_writer

    poser, plan = plan_for(arm_rig, np.linspace(0, 1, 40), size=(32, 24), backend="osmesa",
                           animation="bend", keep=False)
    poser.chunk = 4  # ten parts
    plan = replace(plan, look=replace(plan.look, backend="nonsense"))
    target = tmp_path / "out.mp4"
    with pytest.raises(SkincliError, match="unknown backend"):
        with open_writer(target, 30, len(plan)) as writer:
            for image in parallel.frames_in_order(poser, plan, jobs=2):
                writer.write(image)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_ctrl_c_with_jobs_stops_every_worker_and_leaves_nothing(tmp_path):
    tag = f"SKINCLI_TEST_TAG={uuid.uuid4().hex}"
    env = {**os.environ, "PYOPENGL_PLATFORM": "osmesa", tag.split("=")[0]: tag.split("=")[1]}
    script = Path(sys.executable).with_name("skincli")
    command = [str(script), "render", str(ARM), "-a", "bend", "--fps", "2000", "--size", "64x48",
               "--jobs", "2", "-o", str(tmp_path / "out.mp4")]
    process = subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 60
    # parent + 2 workers, and the encoder has started the (temporary) output
    while ((len(processes_with_env(tag)) < 3 or not any(tmp_path.iterdir()))
           and time.monotonic() < deadline and process.poll() is None):
        time.sleep(0.1)
    os.killpg(process.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole group
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    deadline = time.monotonic() + 10
    while processes_with_env(tag) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert processes_with_env(tag) == []
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------------------
# export --jobs


CAT_VERTICES = 11356


def export_processes(frames: int, suffix: str) -> int:
    """How many processes `export --jobs 2` of the cat really uses for ``frames`` frames."""
    return parallel.export_jobs(2, CAT_VERTICES, suffix, frames)


@pytest.mark.slow
def test_ply_files_with_two_jobs_are_the_bytes_of_one(tmp_path):
    """Parts are whole skinning batches (32 frames of the 11k-vertex cat): 63 frames
    make two, so the second worker's files carry frame numbers from 32 on."""
    assert export_processes(63, ".ply") == 2
    common = ["-a", "walk", "--frames", "0:5", "--fps", "300"]
    assert run("export", *common, "--jobs", "1", "-o", f"{tmp_path}/one/%03d.ply") == 0
    assert run("export", *common, "--jobs", "2", "-o", f"{tmp_path}/two/%03d.ply") == 0
    one, two = file_bytes(tmp_path / "one"), file_bytes(tmp_path / "two")
    assert len(one) == 63 and one == two
    assert b"frame 62," in one["062.ply"][:200]


@pytest.mark.slow
def test_npz_with_two_jobs_holds_the_arrays_of_one(tmp_path):
    assert export_processes(81, ".npz") == 2
    common = ["-a", "walk", "--frames", "0:8", "--fps", "240"]
    assert run("export", *common, "--jobs", "1", "-o", tmp_path / "one.npz") == 0
    assert run("export", *common, "--jobs", "2", "-o", tmp_path / "two.npz") == 0
    one, two = np.load(tmp_path / "one.npz"), np.load(tmp_path / "two.npz")
    assert sorted(one.files) == sorted(two.files)
    for name in one.files:
        np.testing.assert_array_equal(one[name], two[name])
    assert one["positions"].shape[0] == 81


def test_auto_spreads_only_obj_text_over_processes():
    """Formatting OBJ text is the costly part of an export; .npz and .ply are copies."""
    assert parallel.export_jobs("auto", CAT_VERTICES, ".npz", 5000) == 1
    assert parallel.export_jobs("auto", CAT_VERTICES, ".ply", 5000) == 1
    assert parallel.export_jobs("auto", CAT_VERTICES, ".obj", 5000) == parallel.available_cores()
    assert parallel.export_jobs("auto", CAT_VERTICES, ".obj", 10) == 1


def test_the_fork_servers_preload_survives_modules_that_cannot_load():
    """An error while preloading would end the fork server, and every worker with it."""
    script = ("import sys; sys.modules['pyrender'] = None; sys.modules['numba'] = None; "
              "import skincli.preload; print('loaded')")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            cwd=ROOT, timeout=120)
    assert result.returncode == 0 and result.stdout.strip() == "loaded", result.stderr


def test_the_fork_server_ends_without_pythons_shutdown():
    """Its last client gone, the server (which imported numba and pyrender) ends at
    once: the atexit handlers registered before the preload never run, and what it
    printed is still flushed."""
    script = ("import atexit; atexit.register(print, 'shutdown ran'); "
              "import skincli.preload; print('loaded', end='')")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            cwd=ROOT, timeout=120, env={**os.environ, "PYOPENGL_PLATFORM": "osmesa"})
    assert (result.returncode, result.stdout) == (0, "loaded"), result.stderr

