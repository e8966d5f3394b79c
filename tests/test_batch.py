"""``usdanim batch JOBS -o OUT/``: jobs on a Dask cluster, resumable, faults, the report.

Twelve jobs on a LocalCluster of two workers: copies of the sample picture (its
mask and joints) on the 3000-vertex built-in template, with the sample walk or a
40-frame cut of the shared data's CMU walk; most fit;animate, three also render a
contact sheet, one exports glTF; one picture is corrupt and one BVH is not a BVH.
Then: a rerun does no work for the ten; a worker killed mid-run still leaves the
ten done and valid; Ctrl-C stops cleanly; a scheduler and a worker started as
their own processes (``dask scheduler``, ``dask worker``) run jobs by --scheduler.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import one_error

pytestmark = pytest.mark.slow  # whole commands end to end, on Dask clusters

REPO = Path(__file__).resolve().parent.parent
SAMPLES = REPO / "samples"
GOOD = [f"c{k:02d}" for k in range(10)]
RENDERED = {"c02", "c05", "c08"}


def _short_bvh(source: Path, target: Path, frames: int = 40) -> None:
    """The first ``frames`` frames of a BVH file."""
    lines = source.read_text().splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("Frames:"))
    body = lines[at + 2 : at + 2 + frames]
    target.write_text("\n".join([*lines[:at], f"Frames: {len(body)}", lines[at + 1], *body]) + "\n")


@pytest.fixture(scope="module")
def jobs_file(shared_data, builtin_stage, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("jobs")
    inputs = root / "inputs"
    inputs.mkdir()
    for name in ("picture_mask.png", "picture_joints.json", "walk.bvh"):
        shutil.copy(SAMPLES / name, inputs / name)
    shutil.copy(builtin_stage, inputs / "template.usda")
    _short_bvh(shared_data / "bvh" / "cmu_12_01_walk.bvh", inputs / "cmu_walk.bvh")
    picture = (SAMPLES / "picture.png").read_bytes()
    rows = []
    for k, name in enumerate(GOOD):
        (inputs / f"{name}.png").write_bytes(picture)
        steps = "fit;animate;render" if name in RENDERED else "fit;animate"
        if name == "c09":
            steps = "fit;animate;export"
        bvh = "inputs/walk.bvh" if k % 2 else "inputs/cmu_walk.bvh"
        extra = {"size": "96x96", "frames": "4"} if name in RENDERED else {}
        rows.append({"picture": f"inputs/{name}.png", "mask": "inputs/picture_mask.png",
                     "joints": "inputs/picture_joints.json", "bvh": bvh, "steps": steps,
                     "end": "12", **extra})  # fmt: skip
    (inputs / "broken.png").write_bytes(picture[:200])  # a truncated PNG
    (inputs / "bad.bvh").write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 zero 0\n")
    rows.insert(4, {"picture": "inputs/broken.png", "mask": "inputs/picture_mask.png",
                    "bvh": "inputs/walk.bvh", "steps": "fit;animate"})  # fmt: skip
    rows.append({"picture": "inputs/c00.png", "name": "badmotion",
                 "mask": "inputs/picture_mask.png",
                 "joints": "inputs/picture_joints.json", "bvh": "inputs/bad.bvh",
                 "steps": "fit;animate"})  # fmt: skip
    columns = ["name", "picture", "mask", "joints", "template", "bvh", "steps", "end", "size",
               "frames"]  # fmt: skip
    path = root / "jobs.csv"
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({"template": "inputs/template.usda", **row})
    return path


def _batch(jobs: Path, out: Path, *extra: str, env=None) -> subprocess.Popen:
    argv = [sys.executable, "-m", "usdanim", "batch", str(jobs), "-o", str(out), *extra]
    return subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)  # fmt: skip


def _report(out: Path) -> dict:
    return json.loads((out / "report.json").read_text())


def _valid(out: Path, name: str) -> bool:
    from usdanim.app.batch_job import manifest_problem

    data = json.loads((out / name / "job.json").read_text())
    return manifest_problem(out / name, data["key"]) is None


@pytest.fixture(scope="module")
def first_run(jobs_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "out"
    proc = _batch(jobs_file, out, "--workers", "2")
    stdout, stderr = proc.communicate(timeout=900)
    return proc.returncode, stdout, stderr, out


def test_twelve_jobs_ten_done_two_reported(first_run):
    code, stdout, stderr, out = first_run
    assert code == 1, stderr
    assert stdout.strip().splitlines()[-1] == (
        f"batch: 10 done, 2 failed of 12 jobs (0 reused) -> {out}/report.html"
    ), stdout
    errors = stderr.strip().splitlines()
    assert len(errors) == 2, stderr
    assert errors[0].startswith("usdanim batch: error: broken: fit: ") and "broken.png" in errors[0]
    assert errors[1].startswith("usdanim batch: error: badmotion: animate: ")
    assert "bad.bvh" in errors[1]
    report = _report(out)
    assert report["summary"] == {"jobs": 12, "done": 10, "failed": 2, "stopped": 0, "reused": 0}
    rows = {r["job"]: r for r in report["jobs"]}
    assert [r["job"] for r in report["jobs"]][4] == "broken"  # the jobs file's order
    for name in GOOD:
        row = rows[name]
        assert row["status"] == "done" and row["error"] == ""
        assert row["iou"] > 0.9 and row["gate"] == "pass" and row["stretch"] < 0.15
        assert _valid(out, name)
        files = sorted(p.name for p in (out / name).iterdir())
        motion = "walk" if int(name[1:]) % 2 else "cmu_walk"
        assert f"{motion}.usdc" in files and "character.usda" in files and "job.json" in files
        assert (f"{motion}_sheet.png" in files) == (name in RENDERED)
        assert row["thumbnail"] == (f"{name}/{motion}_sheet.png" if name in RENDERED
                                    else f"{name}/character_fit.png")  # fmt: skip
    assert (out / "c09" / "walk.glb").is_file()
    for name in ("broken", "badmotion"):
        assert rows[name]["status"] == "failed"
        assert not (out / name).exists()  # a failed job leaves nothing
    assert sorted(p.name for p in out.iterdir()) == sorted([*GOOD, "report.csv", "report.html",
                                                            "report.json"])  # fmt: skip
    with (out / "report.csv").open() as f:
        table = list(csv.DictReader(f))
    assert [r["job"] for r in table] == [r["job"] for r in report["jobs"]]
    assert {r["status"] for r in table} == {"done", "failed"}
    page = (out / "report.html").read_text()
    assert page.count("<img ") == 10 and "c02/cmu_walk_sheet.png" in page


def test_the_animated_stages_are_valid(first_run):
    from usdanim.usd.validate import errors_only, validate_file

    out = first_run[3]
    for stage in (out / "c00" / "cmu_walk.usdc", out / "c01" / "walk.usdc"):
        assert errors_only(validate_file(stage)) == []


def test_a_rerun_does_no_work_for_the_done_jobs(first_run, jobs_file, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(first_run[3], out)
    before = {n: (out / n / "job.json").stat().st_mtime_ns for n in GOOD}
    stale = out / ".usdanim.job.c00.killed"  # a killed run's work folder
    (stale / "c00").mkdir(parents=True)
    proc = _batch(jobs_file, out, "--workers", "2")
    stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 1, stderr
    assert "batch: 2 of 12 jobs to run" in stdout
    assert "batch: 10 done, 2 failed of 12 jobs (10 reused)" in stdout
    assert {n: (out / n / "job.json").stat().st_mtime_ns for n in GOOD} == before
    assert not stale.exists()
    report = _report(out)
    assert sum(r["reused"] for r in report["jobs"]) == 10
    # a changed output is not valid: that job alone runs again
    (out / "c03" / "walk.usdc").write_bytes(b"changed")
    proc = _batch(jobs_file, out, "--workers", "2", "-q")
    stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 1 and stdout == "", (stdout, stderr)
    assert _report(out)["summary"]["reused"] == 9
    assert _valid(out, "c03")


def test_a_killed_worker_leaves_the_ten_done_and_valid(jobs_file, tmp_path):
    import psutil

    out = tmp_path / "out"
    proc = _batch(jobs_file, out, "--workers", "2")
    killed = None
    deadline = time.monotonic() + 300
    while killed is None and time.monotonic() < deadline:
        work = list(out.glob(".usdanim.job.*")) if out.is_dir() else []
        workers = [c for c in psutil.Process(proc.pid).children()
                   if "resource_tracker" not in " ".join(c.cmdline())]  # fmt: skip
        if work and len(workers) == 2:
            time.sleep(1.0)  # mid-job
            killed = workers[0].pid
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.2)
    assert killed is not None, proc.communicate()
    stdout, stderr = proc.communicate(timeout=900)
    assert proc.returncode == 1, stderr
    assert "batch: 10 done, 2 failed of 12 jobs" in stdout, (stdout, stderr)
    for name in GOOD:
        assert _valid(out, name)
    assert not list(out.glob(".usdanim.*"))


@pytest.mark.parametrize(
    ("signum", "status", "word"),
    [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")],
)
def test_a_signal_stops_cleanly_and_leaves_what_finished(jobs_file, tmp_path, signum, status, word):
    import psutil

    out = tmp_path / "out"
    proc = _batch(jobs_file, out, "--workers", "2")
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and not list(out.glob("c*/job.json")):
        time.sleep(0.2)
    children = psutil.Process(proc.pid).children(recursive=True)
    proc.send_signal(signum)
    t = time.monotonic()
    stdout, stderr = proc.communicate(timeout=60)
    assert time.monotonic() - t < 15
    assert proc.returncode == status, stderr
    assert stderr.strip().splitlines()[-1] == f"usdanim batch: {word}", stderr
    _, alive = psutil.wait_procs(children, timeout=10)
    assert alive == []
    assert not list(out.glob(".usdanim.*"))
    report = _report(out)
    done = [r["job"] for r in report["jobs"] if r["status"] == "done"]
    assert done and report["summary"]["stopped"] > 0
    for name in done:
        assert _valid(out, name)
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == sorted(done)


def test_a_scheduler_and_a_worker_of_their_own(jobs_file, tmp_path):
    """`dask scheduler` and `dask worker` as separate processes: the --scheduler path, and
    DASK_SCHEDULER_ADDRESS by the same code."""
    dask = Path(sys.executable).with_name("dask")
    if not dask.is_file():
        pytest.skip(f"no dask command beside {sys.executable}")
    lines = jobs_file.read_text().splitlines()
    small = jobs_file.parent / "two.csv"
    small.write_text("\n".join([lines[0], lines[1], lines[2]]) + "\n")
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    info = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(info)],
                              env=env, stderr=subprocess.DEVNULL)]  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not info.is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(info.read_text())["address"]
        procs.append(subprocess.Popen([str(dask), "worker", address, "--nworkers", "1",
                                       "--nthreads", "1", "--no-dashboard"],
                                      env=env, stderr=subprocess.DEVNULL))  # fmt: skip
        out = tmp_path / "out"
        proc = _batch(small, out, "--scheduler", address)
        stdout, stderr = proc.communicate(timeout=600)
        assert proc.returncode == 0, stderr
        assert f"on scheduler {address}" in stdout
        assert "batch: 2 done, 0 failed of 2 jobs (0 reused)" in stdout
        assert _report(out)["cluster"].startswith(f"scheduler {address}")
        shutil.rmtree(out / "c00")
        proc = _batch(small, out, env={**os.environ, "DASK_SCHEDULER_ADDRESS": address})
        stdout, stderr = proc.communicate(timeout=600)
        assert proc.returncode == 0, stderr
        assert f"1 of 2 jobs to run on scheduler {address}" in stdout
        for name in ("c00", "c01"):
            assert _valid(out, name)
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            p.wait(timeout=30)


# -- the jobs file (no cluster) ----------------------------------------------------------


def test_bad_jobs_files_are_one_line_and_write_nothing(run_cli, tmp_path):
    shutil.copy(SAMPLES / "picture.png", tmp_path / "p.png")
    out = tmp_path / "out"
    cases = [
        ("picture,colour\np.png,red\n", "jobs.csv:1: column 2 ('colour'): unknown column"),
        ("picture,bvh\np.png,\n", "jobs.csv:2: column bvh: the animate step needs a motion"),
        ("picture,steps\np.png,fit;paint\n", "jobs.csv:2: column steps: unknown step 'paint'"),
        ("picture,steps\nmissing.png,fit\n", "jobs.csv:2: column picture: "),
        ("picture,steps,rect\np.png,fit,1;2\n", "jobs.csv:2: column rect: expected four numbers"),
        ("picture,steps,end\np.png,fit,x\n", "jobs.csv:2: column end: expected a whole number"),
        ("picture,steps\np.png,render\n", "column steps: render needs the fit"),
        ("picture\n", "the jobs table holds no job"),
    ]
    for text, fragment in cases:
        (tmp_path / "jobs.csv").write_text(text)
        r = run_cli("batch", tmp_path / "jobs.csv", "-o", out)
        one_error(r, "batch", fragment)
        assert not out.exists()
    (tmp_path / "jobs.yaml").write_text("- picture: p.png\n  steps: fit\n  size: big\n")
    r = run_cli("batch", tmp_path / "jobs.yaml", "-o", out)
    one_error(r, "batch", "jobs.yaml:3: column size: expected WIDTHxHEIGHT")
    (tmp_path / "jobs.yaml").write_text("- picture: p.png\n  mood: happy\n")
    one_error(run_cli("batch", tmp_path / "jobs.yaml", "-o", out), "batch",
              "jobs.yaml:2: key 'mood': unknown column")  # fmt: skip
    assert not out.exists()


def test_an_unreachable_scheduler_or_a_missing_dashboard_writes_nothing(run_cli, tmp_path,
                                                                        monkeypatch):  # fmt: skip
    import importlib.util

    shutil.copy(SAMPLES / "picture.png", tmp_path / "p.png")
    (tmp_path / "jobs.csv").write_text("picture,steps\np.png,fit\n")
    out = tmp_path / "out"
    r = run_cli("batch", tmp_path / "jobs.csv", "-o", out, "--scheduler", "tcp://127.0.0.1:9")
    one_error(r, "batch", "tcp://127.0.0.1:9: cannot reach the Dask scheduler")
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "tcp://127.0.0.1:9")
    r = run_cli("batch", tmp_path / "jobs.csv", "-o", out, "--workers", "2")
    one_error(r, "batch", "with DASK_SCHEDULER_ADDRESS leave it out")
    monkeypatch.delenv("DASK_SCHEDULER_ADDRESS")
    if importlib.util.find_spec("bokeh") is None:
        r = run_cli("batch", tmp_path / "jobs.csv", "-o", out, "--dashboard")
        one_error(r, "batch", "the dashboard needs bokeh")
    assert not out.exists()


def test_yaml_and_csv_give_the_same_jobs_and_keys(tmp_path):
    from usdanim.app.jobs import job_key, read_jobs

    for name in ("picture.png", "picture_mask.png", "walk.bvh"):
        shutil.copy(SAMPLES / name, tmp_path / name)
    (tmp_path / "j.csv").write_text(
        "picture,mask,bvh,steps,fps,in_place\n"
        "picture.png,picture_mask.png,walk.bvh;walk.bvh,,,\n"
        "picture.png,,walk.bvh,fit;animate;export,24,true\n"
    )
    (tmp_path / "j.yaml").write_text(
        "- {picture: picture.png, mask: picture_mask.png, bvh: [walk.bvh, walk.bvh]}\n"
        "- picture: picture.png\n  bvh: walk.bvh\n  steps: export;fit;animate\n"
        "  fps: 24\n  in_place: yes\n"
    )
    from usdanim.errors import InputError

    with pytest.raises(InputError, match="two motions have the same file name"):
        read_jobs(tmp_path / "j.csv")
    for suffix in ("csv", "yaml"):
        text = (tmp_path / f"j.{suffix}").read_text().replace("walk.bvh;walk.bvh", "walk.bvh")
        (tmp_path / f"j.{suffix}").write_text(text.replace("[walk.bvh, walk.bvh]", "[walk.bvh]"))
    a, b = read_jobs(tmp_path / "j.csv"), read_jobs(tmp_path / "j.yaml")
    assert [j.name for j in a] == ["picture", "picture_3"]
    assert [j.name for j in b] == ["picture", "picture_2"]  # a YAML job's line
    assert [j.steps for j in a] == [("fit", "animate", "render"), ("fit", "animate", "export")]
    assert a[1].options == {"fps": 24.0, "in_place": True} == b[1].options
    assert [job_key(j, "1") for j in a] == [job_key(j, "1") for j in b]
    assert job_key(a[0], "1") != job_key(a[0], "2")  # the tool's version is in the key
    assert job_key(a[0], "1") != job_key(a[1], "1")
    before = job_key(a[0], "1")
    (tmp_path / "walk.bvh").write_text((tmp_path / "walk.bvh").read_text() + "\n")
    assert job_key(read_jobs(tmp_path / "j.csv")[0], "1") != before  # contents


def test_batch_does_not_load_dask_for_other_commands():
    code = ("import sys; from usdanim.cli import main; main(['fit', '--help']); "
            "main(['batch', '--help']); print(sorted(m for m in sys.modules "
            "if m.split('.')[0] in ('dask', 'distributed')))")  # fmt: skip
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=REPO, check=True)  # fmt: skip
    assert done.stdout.strip().splitlines()[-1] == "[]"


# -- the other steps and the gate, one job at a time (run_job in this process) ----------


def test_the_other_steps_and_the_gate(builtin_stage, tmp_path):
    from fit_family import quadruped_case

    from usdanim import __version__
    from usdanim.app.batch_job import manifest_problem, run_job
    from usdanim.app.jobs import job_key, read_jobs

    for name in ("picture.png", "picture_mask.png", "picture_joints.json", "walk.bvh"):
        shutil.copy(SAMPLES / name, tmp_path / name)
    shutil.copy(builtin_stage, tmp_path / "template.usda")
    animal = quadruped_case(0).save(tmp_path)
    (tmp_path / "jobs.yaml").write_text(
        "- {name: still, picture: picture.png, mask: picture_mask.png, "
        "joints: picture_joints.json, template: template.usda, "
        "steps: cutout;fit;render;export, size: 64x64}\n"
        "- {name: movie, picture: picture.png, mask: picture_mask.png, "
        "joints: picture_joints.json, template: template.usda, bvh: walk.bvh, "
        "steps: fit;animate;render, render: gif, size: 64x64, end: 3}\n"
        f"- {{name: animal, picture: {animal['picture'].name}, mask: {animal['mask'].name}, "
        "template: template.usda, steps: fit}\n"
        f"- {{name: forced, picture: {animal['picture'].name}, mask: {animal['mask'].name}, "
        "template: template.usda, steps: fit, force: true}\n"
    )
    out = tmp_path / "out"
    out.mkdir()
    results = {}
    for job in read_jobs(tmp_path / "jobs.yaml"):
        key = job_key(job, __version__)
        results[job.name] = run_job(job, key, str(out), __version__)
        if results[job.name].status == "done":
            assert manifest_problem(out / job.name, key) is None
    files = sorted(p.name for p in (out / "still").iterdir())
    assert {"cutout.usda", "cutout_plate.png", "character.usda", "character_still.png",
            "character.glb", "job.json"} <= set(files)  # fmt: skip
    assert results["still"].thumbnail == "still/character_still.png"
    assert (out / "movie" / "walk.gif").stat().st_size > 0
    refused = results["animal"]
    assert refused.status == "failed" and refused.quality["gate"] == "refused"
    assert refused.error.startswith(f"fit: {animal['picture']}: ")
    assert "force=true in the jobs file" in refused.error and "--force" not in refused.error
    assert not (out / "animal").exists()
    assert results["forced"].status == "done" and results["forced"].quality["gate"] == "forced"
    assert not list(out.glob(".usdanim.*"))
