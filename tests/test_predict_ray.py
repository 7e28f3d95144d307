"""`wasr predict SOURCE... --ray`: the sources on a local Ray of 2 CPUs (one for the module: its start is slow)."""

import psutil
import pytest

from test_predict_many import OPTIONS, inputs, tree_files  # noqa: F401 -- inputs: the sources' fixture
from test_predict_mods_tree import SEQUENCES, masks, mods_set  # noqa: F401 -- mods_set: a MODS folder's fixture
from wasr.inference import cluster
from wasr.inference.many import predict_many


@pytest.fixture(scope="module")
def local_ray():
    """Ray, imported by wasr when it starts the local node (what keeps its servers on 127.0.0.1)."""
    assert cluster.start("local", 2)
    import ray

    yield ray
    ray.shutdown()


def test_the_local_ray_listens_on_loopback_only(local_ray):
    assert local_ray.util.get_node_ip_address() == "127.0.0.1"
    ours = {psutil.Process().pid, *(p.pid for p in psutil.Process().children(recursive=True))}
    listening = {(c.laddr.ip, c.laddr.port) for c in psutil.net_connections(kind="inet")
                 if c.status == psutil.CONN_LISTEN and c.pid in ours}
    assert listening  # the node's servers (GCS, raylet, workers)
    assert {ip for ip, _ in listening} <= {"127.0.0.1", "::ffff:127.0.0.1", "::1"}, listening


def test_on_ray_the_tree_is_the_one_process_run_s_and_a_failing_source_is_named(local_ray, inputs, tmp_path):
    sources = [str(inputs / "v*.mp4"), inputs / "imgs", inputs / "bad.mp4"]
    here = predict_many(sources, tmp_path / "here", OPTIONS, shard_frames=2)
    seen = []
    on_ray = predict_many(sources, tmp_path / "ray", OPTIONS, shard_frames=2, ray="local", workers=2,
                          progress=lambda done, total, rate: seen.append((done, total, rate)))
    assert tree_files(tmp_path / "ray") == tree_files(tmp_path / "here")  # masks, records, manifests, sources
    assert len(tree_files(tmp_path / "ray")) == 1 + 2 * 2 + 3 * 2 + 5  # sources, 5 runs' manifests and records
    assert on_ray.failed == here.failed == {"bad": f"{inputs / 'bad.mp4'}: not a readable video (corrupt or an "
                                                   "unsupported codec)"}
    assert on_ray.written == 11 and sorted(on_ray.runs) == sorted(here.runs)
    assert [(done, total) for done, total, _ in seen] == [(k, 6) for k in range(1, 7)]
    assert seen[-1][2] == pytest.approx(on_ray.frames_per_s, rel=0.5) and seen[-1][2] > 0
    assert local_ray.is_initialized()  # a Ray the run did not start is left running


def test_on_ray_a_mods_folder_s_sequences_are_tasks_whose_masks_are_the_whole_run_s(local_ray, mods_set, tmp_path):
    dataset, one, tree, _ = mods_set
    run = predict_many([dataset], tmp_path / "ray", OPTIONS, ray="local", workers=2, layout="mods")
    assert sorted(run.runs) == [f"mods/{s}" for s in SEQUENCES] and not run.failed and run.written == 6
    assert masks(tmp_path / "ray" / "mods") == masks(one / "mods")  # the one process's run of the whole folder
    assert tree_files(tmp_path / "ray") == tree_files(tree)  # manifests and sources too: predict_many's tree here


def test_the_command_line_s_bare_ray_runs_the_source_after_it_on_the_local_ray(local_ray, inputs, tmp_path):
    from typer.testing import CliRunner

    from wasr.cli import app

    predict_many([inputs / "v0.mp4"], tmp_path / "here", OPTIONS)
    result = CliRunner().invoke(app, ["predict", "--ray", str(inputs / "v0.mp4"), "--out", str(tmp_path / "ray"),
                                      "--workers", "1", "--random-weights", "--model", "wasr_resnet18", "--size",
                                      "64x48", "--backend", "torch", "--device", "cpu"])
    assert result.exit_code == 0, result.output
    assert f"wrote 3 frames of 1 of 1 sources to {tmp_path / 'ray'}" in result.stdout
    assert tree_files(tmp_path / "ray") == tree_files(tmp_path / "here")


def test_a_killed_worker_is_restarted_and_its_source_redone_whole(local_ray, tmp_path):
    """The worker is killed (SIGKILL) while it writes the video: Ray restarts it, the task runs again, and the
    video's folder is what one run in this process writes."""
    import threading
    import time

    from wasr.data.synthetic import generate_sequence
    from wasr.data.synthetic.writers import write_video

    video = write_video(generate_sequence(5, 12, (96, 72)), tmp_path / "long.mp4", fps=5.0)
    here = predict_many([video], tmp_path / "here", OPTIONS)
    done = {}
    driver = threading.Thread(target=lambda: done.setdefault("run", predict_many([video], tmp_path / "ray", OPTIONS,
                                                                               ray="local", workers=1)))
    driver.start()
    staged = tmp_path / "ray" / "long"
    deadline = time.monotonic() + 120
    while not list(staged.glob(".detections.tmp-*")) and time.monotonic() < deadline:
        time.sleep(0.05)
    pid = int(next(staged.glob(".detections.tmp-*")).name.split("tmp-")[1].split(".")[0])
    assert psutil.Process(pid).cmdline()[0].startswith("ray::Worker")
    psutil.Process(pid).kill()
    driver.join(timeout=240)
    run = done["run"]
    assert not run.failed and run.runs["long"].written == 12
    assert tree_files(tmp_path / "ray") == tree_files(tmp_path / "here") and here.written == 12
