"""fibertab sweep: plans, and sweeps on a real Dask cluster on localhost.

The cluster is a real ``dask scheduler`` and two real ``dask worker`` processes (one thread each)
over TCP on 127.0.0.1, on ports the system picks; every process is killed at the end. Workers run
with ``SOURCE_DATE_EPOCH`` set, and so do the exports the sweep's files are compared with, so
that equal tables are equal files, byte for byte (fibertab.io.schema.created).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import fibertab
from fibertab.io import exrio
from fibertab.tabulate import sweep as sw
from fibertab.errors import ParameterError, PlanError

distributed = pytest.importorskip("distributed", reason="the sweep extra (dask[distributed]) is not installed")

EPOCH = "1767225600"  # 2026-01-01T00:00:00Z
ROOT = Path(fibertab.__file__).resolve().parent.parent
ENV = {**os.environ, "SOURCE_DATE_EPOCH": EPOCH,
       "PYTHONPATH": os.pathsep.join(p for p in [str(ROOT), str(ROOT / "cli"), os.environ.get("PYTHONPATH")] if p)}
START_TIMEOUT = 60.0
TINY = ["-p", "theta_l_samples=4", "-p", "phi_l_samples=4", "-p", "theta_v_samples=4", "-p", "phi_e_samples=6",
        "-p", "heights=3"]


class LocalDask:
    """A `dask scheduler` and `dask worker` processes on 127.0.0.1, always torn down."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.procs: list[subprocess.Popen] = []
        self.workers: dict[str, subprocess.Popen] = {}
        self.address = ""
        self._n = 0

    def _spawn(self, args: list[str], log: str) -> subprocess.Popen:
        out = open(self.folder / log, "wb")
        proc = subprocess.Popen([sys.executable, "-m", "dask", *args], stdout=out, stderr=subprocess.STDOUT,
                                env=ENV, start_new_session=True)
        out.close()
        self.procs.append(proc)
        return proc

    def start(self, n_workers: int) -> None:
        info = self.folder / "scheduler.json"
        self._spawn(["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                     "--scheduler-file", str(info)], "scheduler.log")
        deadline = time.monotonic() + START_TIMEOUT
        while not info.is_file() or not info.read_text().strip():
            if time.monotonic() > deadline:
                raise RuntimeError("the dask scheduler did not start: " + (self.folder / "scheduler.log").read_text())
            time.sleep(0.1)
        self.address = json.loads(info.read_text())["address"]
        for _ in range(n_workers):
            self.start_worker()
        self.wait_workers(n_workers)

    def start_worker(self) -> str:
        self._n += 1
        name = f"w{self._n}"
        self.workers[name] = self._spawn(["worker", self.address, "--nthreads", "1", "--nworkers", "1",
                                          "--no-nanny", "--no-dashboard", "--host", "127.0.0.1", "--name", name,
                                          "--death-timeout", "60"], f"{name}.log")
        return name

    def client(self):
        return distributed.Client(self.address, timeout="30s", set_as_default=False)

    def wait_workers(self, n: int) -> dict[str, str]:
        """Wait until exactly the live workers are registered; {name: address}."""
        with self.client() as c:
            c.wait_for_workers(n, timeout=START_TIMEOUT)
            deadline = time.monotonic() + START_TIMEOUT
            while True:
                info = c.scheduler_info()["workers"]
                if len(info) == n:
                    return {w["name"]: a for a, w in info.items()}
                if time.monotonic() > deadline:
                    raise RuntimeError(f"{len(info)} workers registered, expected {n}")
                time.sleep(0.1)

    def wait_idle(self) -> None:
        with self.client() as c:
            deadline = time.monotonic() + START_TIMEOUT
            while any(c.processing().values()):
                if time.monotonic() > deadline:
                    raise RuntimeError("the workers are still busy")
                time.sleep(0.1)

    def kill_worker(self, name: str) -> None:
        proc = self.workers.pop(name)
        proc.kill()
        proc.wait(timeout=30)

    def stop(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            proc.wait(timeout=30)


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    cluster = LocalDask(tmp_path_factory.mktemp("dask"))
    try:
        cluster.start(2)
        yield cluster
    finally:
        cluster.stop()


@pytest.fixture
def two_workers(dask_cluster):
    """The module's cluster with two live workers (a test that killed one gets a new one)."""
    live = {n: p for n, p in dask_cluster.workers.items() if p.poll() is None}
    dask_cluster.workers = live
    while len(dask_cluster.workers) < 2:
        dask_cluster.start_worker()
    dask_cluster.wait_workers(2)
    return dask_cluster


def manifest_lines(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / sw.MANIFEST).read_text().splitlines()]


def partials(folder: Path) -> list[Path]:
    return sorted(folder.glob(exrio.TMP_PREFIX + "*"))


def stamps(folder: Path) -> dict[str, int]:
    """The modification times of the tables under their final names."""
    return {p.name: p.stat().st_mtime_ns for p in folder.glob("*.exr") if not p.name.startswith(".")}


def sweep_cli(*args: str, timeout: float = 240.0, **kw) -> subprocess.Popen:
    """The sweep command in a process of its own (for signals)."""
    return subprocess.Popen([sys.executable, "-m", "fibertab_cli", "sweep", *args], env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def wait_rows(folder: Path, n: int, proc: subprocess.Popen, timeout: float = 120.0) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        path = folder / sw.MANIFEST
        if path.is_file():
            rows = path.read_text().count("\n")
            if rows >= n:
                return rows
        if proc.poll() is not None:
            raise AssertionError(f"the sweep ended (exit {proc.returncode}) before {n} rows: {proc.communicate()}")
        time.sleep(0.02)
    raise AssertionError(f"no {n} manifest rows within {timeout} s")


# ---------------------------------------------------------------- no cluster needed


def test_stream_table_writes_the_bytes_of_write_table(tmp_path, monkeypatch, runtime):
    from fibertab.tabulate import make_spec, tabulate

    monkeypatch.setenv("SOURCE_DATE_EPOCH", EPOCH)
    for kw in (dict(heights=5), dict(height=0.5, precision="half"), dict(heights=3, fold=True, quantity="brdf")):
        spec = make_spec("hast2006", theta_l=6, phi_l=6, theta_v=4, phi_e=6, **kw)
        tab = tabulate(spec, runtime)
        whole = exrio.write_table(tmp_path / "whole.exr", tab, overwrite=True)
        with exrio.stream_table(tmp_path / "rows.exr", spec, tab.device, overwrite=True) as write:
            for y in range(0, spec.image_shape[0], 5):  # blocks that do not align with H slices
                write({c: v[y:y + 5] for c, v in tab.channels.items()})
        assert (tmp_path / "rows.exr").read_bytes() == whole.read_bytes(), kw


def test_source_date_epoch_fixes_created_and_nothing_else(tmp_path, monkeypatch, runtime):
    from fibertab.errors import ParameterError
    from fibertab.tabulate import make_spec, tabulate

    tab = tabulate(make_spec("banks1994", theta_l=4, phi_l=4, theta_v=4, phi_e=4), runtime)
    monkeypatch.setenv("SOURCE_DATE_EPOCH", EPOCH)
    a = exrio.write_table(tmp_path / "a.exr", tab)
    assert exrio.read_header(a)["generator"]["created"] == "2026-01-01T00:00:00+00:00"
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1767225601")
    b = exrio.write_table(tmp_path / "b.exr", tab)
    assert a.read_bytes() != b.read_bytes() and sw.same_table(a, b)
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "tomorrow")
    with pytest.raises(ParameterError, match="SOURCE_DATE_EPOCH must be a whole number"):
        exrio.write_table(tmp_path / "c.exr", tab)
    assert not (tmp_path / "c.exr").exists()


def test_stream_table_short_of_rows_leaves_nothing(tmp_path, runtime):
    from fibertab.errors import TableFileError
    from fibertab.tabulate import make_spec, tabulate

    spec = make_spec("banks1994", theta_l=4, phi_l=4, theta_v=4, phi_e=4)
    tab = tabulate(spec, runtime)
    with pytest.raises(TableFileError, match="3 of its 16 rows"):
        with exrio.stream_table(tmp_path / "t.exr", spec, tab.device) as write:
            write({c: v[:3] for c, v in tab.channels.items()})
    assert list(tmp_path.iterdir()) == []


def test_plan_product_tables_and_ranges():
    doc = {"model": "hast2006", "resolution": 4, "product": {"exponent": [10, 20], "lobe": ["phong", "blinn"]},
           "tables": [{"quantity": "intensity"}, {"quantity": "brdf", "heights": 3}]}
    rows = sw.expand(doc, ["spec_cos=true,false"])
    assert len(rows) == 2 * 2 * 2 * 2
    assert {r["quantity"] for r in rows} == {"intensity", "brdf"}
    assert sw.parse_item("exponent=10:40:4") == ("exponent", [10.0, 20.0, 30.0, 40.0])
    assert sw.parse_item("fold=true") == ("fold", [True])
    with pytest.raises(PlanError, match="unknown key 'expnent'"):
        sw.expand({"expnent": 3})
    with pytest.raises(PlanError, match="also in the product"):
        sw.expand({"product": {"exponent": [1]}, "tables": [{"exponent": 2}]})
    with pytest.raises(PlanError, match="non-empty list"):
        sw.expand({"product": {"exponent": []}})


def test_names_are_stable_however_the_plan_spells_a_table():
    a = sw.plan_jobs([{"exponent": 20, "resolution": 4, "heights": 3}])[0]
    b = sw.plan_jobs([{"exponent": 20.0, "lobe": "phong", "theta_l_samples": 4, "phi_l_samples": 4, "theta_v_samples": 4,
                       "phi_e_samples": 4,
                       "heights": 3, "quantity": "intensity", "model": "hast2006"}])[0]
    c = sw.plan_jobs([{"exponent": 21, "resolution": 4, "heights": 3}])[0]
    assert a.ok and a.name == b.name and a.name != c.name
    assert a.name == "hast2006_exponent=20_lobe=phong_spec_cos=false_4x4x4x4x3_intensity_float_adapted.exr"
    # the same table twice is one job; bad rows get their error
    jobs = sw.plan_jobs([{"exponent": 20, "resolution": 4, "heights": 3}, {"exponent": 20.0, "resolution": 4,
                                                                          "heights": 3}, {"exponent": -1}])
    assert len(jobs) == 2 and not jobs[1].ok and "exponent" in jobs[1].error


def test_export_and_plans_share_one_settings_to_spec(run, tmp_path, monkeypatch):
    """fibertab export and a plan's rows go through fibertab.tabulate.spec_from_settings, with
    the same settings for the same table; a count is never read as "the default"."""
    from fibertab.tabulate import settings as st

    calls = []
    real = st.spec_from_settings

    def spy(settings, parameters=None):
        calls.append(({k: v for k, v in settings.items() if v is not None}, dict(parameters or {})))
        return real(settings, parameters)

    monkeypatch.setattr(st, "spec_from_settings", spy)
    monkeypatch.setattr(fibertab.tabulate, "spec_from_settings", spy)
    job = sw.plan_jobs([{"model": "poulin1990", "d": 4, "exponent": 30, "resolution": 4, "phi_e_samples": 6,
                         "fold": True}])[0]
    assert job.ok, job.error
    res = run("export", "poulin1990", "-o", tmp_path / "t.exr", "-p", "d=4", "-n", "30", "-r", "4",
              "--phi-e-samples", "6", "--fold", "-q")
    assert res.exit_code == 0, res.output
    (plan_settings, plan_params), (cli_settings, cli_params) = calls
    assert plan_params == {"d": 4, "exponent": 30} and cli_params == {"d": 4.0, "exponent": 30.0}
    for k in ("model", "resolution", "phi_e_samples", "fold"):
        assert plan_settings[k] == cli_settings[k], k
    assert job.settings == {"quantity": "intensity", "precision": "float", "sampling": "adapted", "fold": True,
                            "theta_l_samples": 4, "phi_l_samples": 4, "theta_v_samples": 4, "phi_e_samples": 6}
    assert [a["count"] for a in exrio.read_header(tmp_path / "t.exr")["axes"]] == [a.count for a in job.spec.axes]
    with pytest.raises(ParameterError, match=r"resolution of axis theta_l must lie in \[2, 4096\]"):
        st.spec_from_settings({"theta_l_samples": 0, "resolution": 8})


def test_the_0_2_plan_keys_still_count_samples_with_a_warning(run, tmp_path):
    """A 0.2.0 plan's theta_l (a sample count, where plot --theta-l is degrees) reads as
    theta_l_samples, says so once, and names the same table."""
    new = sw.plan_jobs(sw.expand({"resolution": 4, "heights": 3, "theta_l_samples": 6}))[0]
    with pytest.warns(FutureWarning, match="'theta_l' is now 'theta_l_samples'"):
        old = sw.plan_jobs(sw.expand({"resolution": 4, "heights": 3, "theta_l": 6}))[0]
    assert old.ok and old.name == new.name and old.settings == new.settings
    with pytest.warns(FutureWarning, match=r"-p phi_e=6: 'phi_e' is now 'phi_e_samples'"):
        assert sw.expand({}, ["phi_e=6"]) == [{"phi_e_samples": 6}]
    with pytest.raises(PlanError, match="'theta_v' and 'theta_v_samples' are the same setting"):
        sw.expand({"theta_v": 4, "theta_v_samples": 4})
    res = run("sweep", "-o", tmp_path / "out", "-p", "theta_l=4", *TINY[2:], "--dry-run")
    assert res.exit_code == 0, res.output
    warning = [line for line in res.stderr.splitlines() if "theta_l" in line]
    assert warning == ["Warning: -p theta_l=4: 'theta_l' is now 'theta_l_samples' (a number of samples; theta_l "
                       "alone is an angle elsewhere); the old key goes in fibertab 0.4"]


def test_slab_ranges_cover_h_in_order():
    spec = sw.plan_jobs([{"resolution": 4, "heights": 7}])[0].spec
    per_h = spec.cells // 7
    assert sw.slab_ranges(spec, None) == [(0, 7)]
    assert sw.slab_ranges(spec, 3 * per_h) == [(0, 3), (3, 6), (6, 7)]
    assert sw.slab_ranges(spec, 1) == [(h, h + 1) for h in range(7)]  # at least one H slice
    four_d = sw.plan_jobs([{"resolution": 4, "height": 0.5}])[0].spec
    assert sw.slab_ranges(four_d, 1) == [(0, 1)]


def test_a_retried_task_takes_the_file_its_lost_attempt_wrote(tmp_path, monkeypatch):
    """run_table's reuse: a file of this very table already in the folder (written by an attempt
    whose worker died before its result reached the client) is taken, not recomputed; a file of
    another table under the name is recomputed."""
    monkeypatch.setenv("SOURCE_DATE_EPOCH", EPOCH)
    (tmp_path / "probe").write_text("")
    job, other = sw.plan_jobs([{"resolution": 4, "heights": 3, "exponent": e} for e in (10, 30)])
    first = sw.run_table(job.name, job.spec, str(tmp_path), "probe", None, 1 << 20, False)
    assert first["status"] == "ok" and not first.get("reused")
    stamp = (tmp_path / job.name).stat().st_mtime_ns
    again = sw.run_table(job.name, job.spec, str(tmp_path), "probe", None, 1 << 20, True)
    assert again["reused"] and again["sha256"] == first["sha256"]
    assert (tmp_path / job.name).stat().st_mtime_ns == stamp
    sw.run_table(other.name, other.spec, str(tmp_path), "probe", None, 1 << 20, False)
    (tmp_path / other.name).replace(tmp_path / job.name)  # the wrong table under the name
    fixed = sw.run_table(job.name, job.spec, str(tmp_path), "probe", None, 1 << 20, True)
    assert not fixed.get("reused") and fixed["sha256"] == first["sha256"]
    # without the probe the worker does not write: the row carries the arrays
    row = sw.run_table(other.name, other.spec, str(tmp_path), "no-such-probe", None, 1 << 20, True)
    assert row["written_by"] == "client" and set(row["channels"]) == {"diffuse", "specular"}


def test_dry_run_lists_tables_and_size(run, tmp_path):
    res = run("sweep", "-o", tmp_path / "out", "-p", "exponent=10,20,40", "-p", "lobe=phong,blinn", *TINY,
              "-p", "fold=false", "--dry-run")
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    assert sum(line.startswith("todo") for line in lines) == 6
    cells = 4 * 4 * 4 * 6 * 3
    assert f"6 to compute ({6 * cells} cells, {6 * cells * 8 / 1024:.1f} KiB of pixels)" in lines[-1]
    assert not (tmp_path / "out").exists()


def test_plan_errors_are_usage_errors(run, tmp_path):
    plan = tmp_path / "plan.toml"
    plan.write_text("exponnent = 3\n")
    res = run("sweep", plan, "-o", tmp_path / "out")
    assert res.exit_code == 2 and "unknown key 'exponnent'" in res.output
    plan.write_text("exponent = [3\n")
    res = run("sweep", plan, "-o", tmp_path / "out")
    assert res.exit_code == 2 and "not valid TOML" in res.output
    res = run("sweep", "-o", tmp_path / "out")
    assert res.exit_code == 2 and "give a PLAN" in res.output


def test_unreachable_scheduler_is_a_clear_error(run, tmp_path):
    import socket

    with socket.socket() as s:  # a port that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    res = run("sweep", "-o", tmp_path / "out", *TINY, "--scheduler", f"tcp://127.0.0.1:{port}",
              "--connect-timeout", 1)
    assert res.exit_code == 1
    assert f"Error: cannot reach the Dask scheduler at tcp://127.0.0.1:{port}" in res.output
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------- on the cluster


PLAN12 = """
model = "hast2006"
theta_l_samples = 4
phi_l_samples = 4
theta_v_samples = 4
phi_e_samples = 6
heights = 3

[product]
exponent = [5, 20, 80]
lobe = ["phong", "blinn"]
quantity = ["intensity", "brdf"]
"""


@pytest.mark.slow  # a Dask cluster
def test_sweep_manifest_checksums_and_export_identity(run, two_workers, tmp_path, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", EPOCH)
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN12)
    out = tmp_path / "out"
    res = run("sweep", plan, "-o", out, "--scheduler", two_workers.address)
    assert res.exit_code == 0, res.output
    rows = manifest_lines(out)
    assert len(rows) == 12 and all(r["status"] == "ok" for r in rows)
    assert "12 written, 0 already done, 0 failed" in res.stdout
    files = sorted(stamps(out))
    assert files == sorted(r["path"] for r in rows)
    for r in rows:
        path = out / r["path"]
        assert r["sha256"] == sw.sha256_file(path) and r["bytes"] == path.stat().st_size
        assert r["cells"] == 4 * 4 * 4 * 6 * 3 and r["written_by"] == "worker"
        assert r["timings"]["tabulate_s"] > 0 and r["timings"]["write_s"] > 0
        assert r["model"] == "hast2006" and r["parameters"]["exponent"] in (5.0, 20.0, 80.0)
    assert len({r["worker"] for r in rows}) == 2  # both workers took part

    # the same tables from `fibertab export`: the same files, byte for byte
    for r in rows[::5]:
        p = r["parameters"]
        exported = tmp_path / "export.exr"
        res = run("export", "-o", exported, "-n", p["exponent"], "--lobe", p["lobe"], "--theta-l-samples", 4, "--phi-l-samples", 4,
                  "--theta-v-samples", 4, "--phi-e-samples", 6, "--heights", 3, "--quantity", r["settings"]["quantity"], "--force",
                  "-q")
        assert res.exit_code == 0, res.output
        assert exported.read_bytes() == (out / r["path"]).read_bytes(), r["name"]

    # without SOURCE_DATE_EPOCH only generator.created differs
    monkeypatch.delenv("SOURCE_DATE_EPOCH")
    time.sleep(1.1)
    assert run("export", "-o", exported, "-n", 5, "--theta-l-samples", 4, "--phi-l-samples", 4, "--theta-v-samples", 4, "--phi-e-samples", 6,
               "--heights", 3, "--force", "-q").exit_code == 0
    (twin,) = [out / r["path"] for r in rows if r["parameters"]["exponent"] == 5 and r["parameters"]["lobe"] == "phong"
               and r["settings"]["quantity"] == "intensity"]
    assert exported.read_bytes() != twin.read_bytes()
    assert sw.same_table(exported, twin)

    # the client writes when asked to, the same bytes (the client's SOURCE_DATE_EPOCH now)
    monkeypatch.setenv("SOURCE_DATE_EPOCH", EPOCH)
    res = run("sweep", "-o", tmp_path / "viaclient", "--writer", "client", "--scheduler", two_workers.address,
              "-p", "exponent=5,20", "-p", "quantity=brdf", "-p", "lobe=blinn", *TINY[:-2], "-p", "phi_e_samples=6",
              "-p", "heights=3")
    assert res.exit_code == 0, res.output
    for r in manifest_lines(tmp_path / "viaclient"):
        assert r["written_by"] == "client"
        assert (tmp_path / "viaclient" / r["path"]).read_bytes() == (out / r["path"]).read_bytes()

    # a rerun finds everything done and touches nothing
    before = stamps(out)
    res = run("sweep", plan, "-o", out, "--scheduler", two_workers.address)
    assert res.exit_code == 0 and "0 written, 12 already done" in res.stdout
    assert len(manifest_lines(out)) == 12
    assert stamps(out) == before


@pytest.mark.slow  # a Dask cluster
def test_bad_rows_are_recorded_and_the_others_go_on(run, two_workers, tmp_path):
    plan = tmp_path / "plan.toml"
    plan.write_text("""
theta_l_samples = 4
phi_l_samples = 4
theta_v_samples = 4
phi_e_samples = 4
heights = 3
[[tables]]
exponent = 10
[[tables]]
exponent = -1          # out of range
[[tables]]
model = "banks1994"
compensation = 0.5
[[tables]]
model = "banks1994"
d = 3                  # a poulin1990 parameter
[[tables]]
theta_l_samples = 5
fold = true            # folding needs even resolutions
""")
    out = tmp_path / "out"
    res = run("sweep", plan, "-o", out, "--scheduler", two_workers.address)
    assert res.exit_code == 3, res.output
    assert "3 of 5 tables failed" in res.output
    rows = {r["name"]: r for r in manifest_lines(out)}
    failed = [r for r in rows.values() if r["status"] == "failed"]
    assert len(failed) == 3 and all(r["path"] is None for r in failed)
    errors = " | ".join(r["error"] for r in failed)
    assert "exponent" in errors and "has no parameter 'd'" in errors and "even resolution" in errors
    ok = [r for r in rows.values() if r["status"] == "ok"]
    assert sorted(r["model"] for r in ok) == ["banks1994", "hast2006"]
    for r in ok:
        assert exrio.read_table(out / r["path"]).meta["model"]["name"] == r["model"]


@pytest.mark.slow  # a Dask cluster
def test_an_error_on_the_workers_fails_its_tables_only(run, two_workers, tmp_path):
    out = tmp_path / "out"
    res = run("sweep", "-o", out, "-p", "exponent=10,20", *TINY, "--device", "no-such-device",
              "--scheduler", two_workers.address)
    assert res.exit_code == 2, res.output
    rows = manifest_lines(out)
    assert len(rows) == 2 and all(r["status"] == "failed" for r in rows)
    assert all("no OpenCL device matches 'no-such-device'" in r["error"] for r in rows)
    assert stamps(out) == {} and partials(out) == []


@pytest.mark.slow  # a Dask cluster
def test_slab_split_table_equals_the_single_machine_table(run, two_workers, tmp_path, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", EPOCH)
    args = ["-p", "exponent=30", "-p", "theta_l_samples=4", "-p", "phi_l_samples=6", "-p", "theta_v_samples=4",
            "-p", "phi_e_samples=4",
            "-p", "heights=7", "--scheduler", two_workers.address]
    per_h = 4 * 6 * 4 * 4
    res = run("sweep", "-o", tmp_path / "slabs", "--slab-cells", 2 * per_h, *args)
    assert res.exit_code == 0, res.output
    (row,) = manifest_lines(tmp_path / "slabs")
    assert row["status"] == "ok" and row["slabs"] == 4 and row["written_by"] == "client"
    assert len(row["workers"]) == 2  # the slabs went to both workers
    split = tmp_path / "slabs" / row["path"]
    assert row["sha256"] == sw.sha256_file(split)
    res = run("sweep", "-o", tmp_path / "whole", *args)
    assert res.exit_code == 0, res.output
    (whole,) = manifest_lines(tmp_path / "whole")
    assert "slabs" not in whole
    assert split.read_bytes() == (tmp_path / "whole" / whole["path"]).read_bytes()
    exported = tmp_path / "export.exr"
    assert run("export", "-o", exported, "-n", 30, "--theta-l-samples", 4, "--phi-l-samples", 6, "--theta-v-samples", 4, "--phi-e-samples", 4,
               "--heights", 7, "-q").exit_code == 0
    assert exported.read_bytes() == split.read_bytes()
    d = exrio.read_table(split).channels["diffuse"]
    assert d.shape == (7 * 4 * 4, 6 * 4) and np.all(np.isfinite(d))


PLAN_LARGER = """
theta_l_samples = 16
phi_l_samples = 16
theta_v_samples = 16
phi_e_samples = 16
heights = 12
[product]
exponent = [4, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256, 384, 512]
"""


@pytest.mark.slow
def test_killed_worker_then_rerun_recomputes_nothing(two_workers, tmp_path):
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN_LARGER)
    out = tmp_path / "out"
    proc = sweep_cli(str(plan), "-o", str(out), "--scheduler", two_workers.address)
    try:
        at_kill = wait_rows(out, 1, proc)
        two_workers.kill_worker("w2" if "w2" in two_workers.workers else sorted(two_workers.workers)[-1])
        stdout, stderr = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, stderr
    assert at_kill < 14  # the worker died mid-sweep
    rows = manifest_lines(out)
    assert len(rows) == 14 and all(r["status"] == "ok" for r in rows)
    assert len({r["name"] for r in rows}) == 14  # every table once
    assert partials(out) == []  # a worker killed while writing leaves its temporary file; the sweep removes it
    for r in rows:
        assert sw.verified(out, r)
        exrio.read_table(out / r["path"])
    before = stamps(out)
    rerun = subprocess.run([sys.executable, "-m", "fibertab_cli", "sweep", str(plan), "-o", str(out),
                            "--scheduler", two_workers.address], env=ENV, capture_output=True, text=True,
                           timeout=240)
    assert rerun.returncode == 0, rerun.stderr
    assert "0 written, 14 already done" in rerun.stdout
    assert len(manifest_lines(out)) == 14
    assert stamps(out) == before
    assert partials(out) == []


@pytest.mark.slow
def test_sigint_to_the_client_leaves_no_partial_file(two_workers, tmp_path):
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN_LARGER)
    out = tmp_path / "out"
    proc = sweep_cli(str(plan), "-o", str(out), "--scheduler", two_workers.address, "--writer", "client")
    try:
        wait_rows(out, 1, proc)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr
    two_workers.wait_idle()
    assert partials(out) == []
    rows = {r["name"]: r for r in manifest_lines(out)}
    assert 1 <= len(rows) < 14
    for p in map(out.joinpath, stamps(out)):  # whatever is under a final name is a whole table
        if p.name in rows:
            assert sw.verified(out, rows[p.name])
        else:  # written, and Ctrl-C came before its manifest row: whole, and recomputed on the rerun
            exrio.read_table(p)
    rerun = subprocess.run([sys.executable, "-m", "fibertab_cli", "sweep", str(plan), "-o", str(out),
                            "--scheduler", two_workers.address, "-q"], env=ENV, capture_output=True, text=True,
                           timeout=240)
    assert rerun.returncode == 0, rerun.stderr
    assert f"{14 - len(rows)} written, {len(rows)} already done" in rerun.stdout
    assert all(sw.verified(out, r) for r in sw.read_manifest(out).values())


@pytest.mark.slow
def test_embedded_local_cluster(run, tmp_path):
    res = run("sweep", "-o", tmp_path / "out", "--workers", 1, "-p", "model=banks1994", "-p", "exponent=5,50",
              *TINY[:-2])
    assert res.exit_code == 0, res.output
    assert "a local cluster of 1 worker" in res.output
    try:
        import bokeh  # noqa: F401 - the dashboard needs it
        assert "Dask dashboard: http://127.0.0.1:" in res.output
    except ImportError:
        pass
    rows = manifest_lines(tmp_path / "out")
    assert len(rows) == 2 and all(sw.verified(tmp_path / "out", r) for r in rows)


def test_the_interrupt_message_names_only_a_manifest_that_exists(tmp_path):
    from fibertab_cli.sweep_cmd import _what_is_kept

    assert _what_is_kept(sw, tmp_path / "missing") == (f"no table was recorded as finished in "
                                                       f"{tmp_path / 'missing' / sw.MANIFEST}; rerun the same "
                                                       "command to start")
    sw.append_row(tmp_path, {"name": "a.exr", "status": "failed"})
    assert "no table was recorded" in _what_is_kept(sw, tmp_path)
    sw.append_row(tmp_path, {"name": "b.exr", "status": "ok"})
    assert _what_is_kept(sw, tmp_path) == (f"{tmp_path / sw.MANIFEST} lists the 1 finished table; "
                                           "rerun the same command to go on")


@pytest.mark.slow
def test_ctrl_c_on_an_embedded_cluster_is_one_line_and_leaves_no_partial_file(tmp_path):
    """Ctrl-C in a terminal reaches the whole process group, the embedded cluster's workers too:
    the sweep still ends with one line on stderr (no Dask log lines, no worker tracebacks), no
    temporary file in the folder, and a message that names the manifest only if it exists."""
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN_LARGER)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "fibertab_cli", "sweep", str(plan), "-o", str(out), "--workers",
                             "2"], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not partials(out) if out.is_dir() else True:  # a worker is writing a table
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.005)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert "Traceback" not in stderr and "distributed." not in stderr, stderr
    assert [line for line in lines if line.startswith("Error:")] == lines[-1:], stderr
    # the rest is the sweep's own: its first lines and a line per finished table
    assert all(line.startswith(("sweep: ", "Dask dashboard: ", "[")) for line in lines[:-1]), stderr
    assert partials(out) == []
    if (out / sw.MANIFEST).is_file():
        assert f"{out / sw.MANIFEST} lists the" in lines[-1]
    else:
        assert lines[-1] == (f"Error: interrupted; no table was recorded as finished in {out / sw.MANIFEST}; "
                             "rerun the same command to start")
