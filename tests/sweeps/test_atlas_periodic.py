"""The atlas on a periodic path (``fbl atlas --trajectory T --peak-tilts ...``, :mod:`sweeps.atlas_periodic`).

* Its cells are the Floquet penalty of each gain pair (:func:`fbl.analysis.penalty.periodic_el_penalty`), bit for
  bit, with each boundary's orbit residual and the path's period.
* It does not depend on how its cells were cut into chunks, nor on where the chunks ran (here, on local
  processes, on Dask), and an interrupted run resumes with exactly the missing chunks.
* A simulated bisection on the path agrees with a cell within 1 %.
* The command refuses options that belong to the other kind of atlas, and paths the rotors cannot fly, before any
  work.

The path is the 0.2 m figure-eight at 10 deg peak tilt (1.96 s period), paper-x on the N-E plant: a few seconds a
boundary.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from fbl.analysis.floquet import period_ticks
from fbl.analysis.penalty import periodic_el_penalty
from fbl.cli.app import main
from fbl.dynamics.presets import preset
from sweeps.atlas import atlas
from sweeps.atlas_verify import verify_cells
from trajectories.registry import TrajectorySpec

KP = np.array([300.0, 600.0])
KD = np.array([30.0])
PATH = {"plant": "analytic", "radius": 0.2, "trajectory": "lissajous"}


@pytest.fixture(scope="module")
def vehicle():
    return preset("paper-x")


@pytest.fixture(scope="module")
def reference(vehicle):
    return atlas(vehicle, [10.0], KP, KD, chunk_pairs=2, **PATH)


def test_periodic_atlas_is_the_floquet_penalty_of_each_cell(vehicle, reference):
    a = reference
    p = periodic_el_penalty(vehicle, KP, KD[0], "lissajous", 10.0, "analytic", radius=0.2)
    assert a.ki.shape == (1, 2, 1, 2) and a.trajectory == "lissajous" and not a.is_helix
    assert np.array_equal(a.ki[0, :, 0], p.ki[0]) and np.array_equal(a.status[0, :, 0], p.status[0])
    assert np.array_equal(a.residual[0, :, 0], p.residual[0])
    assert np.all(a.status == "ok") and np.all(a.residual < 1e-10)
    assert a.period_ticks.tolist() == [period_ticks(TrajectorySpec(name="lissajous", radius=0.2,
                                                                   peak_tilt=10.0).build(), 1000.0)]
    # E-L loses some of c-E-L's range on a path that tilts, and no more than all of it
    assert np.all((a.penalty > 0) & (a.penalty < 1))
    d = a.as_dict()
    assert d["trajectory"] == "lissajous" and d["period_s"] == [a.period_ticks[0] / 1000.0]
    assert np.array(d["orbit_residual"]["cel"]).shape == (1, 2, 1)


def test_periodic_atlas_does_not_depend_on_its_chunks_or_where_they_ran(vehicle, reference):
    one = atlas(vehicle, [10.0], KP, KD, chunk_pairs=1, **PATH)
    procs = atlas(vehicle, [10.0], KP, KD, chunk_pairs=1, processes=2, **PATH)
    for other in (one, procs):
        assert np.array_equal(other.ki, reference.ki) and np.array_equal(other.residual, reference.residual)
        assert np.array_equal(other.status, reference.status)
    assert procs.extra["chunks"]["processes"] == 2 and procs.extra["chunks"]["chunks_computed"] == 2


def test_interrupted_periodic_atlas_resumes_with_exactly_the_missing_chunks(vehicle, reference, tmp_path):
    kp = np.array([300.0, 600.0, 450.0])  # chunks of two pairs and of one
    first = atlas(vehicle, [10.0], kp, KD, chunk_pairs=2, checkpoint=tmp_path, **PATH)
    chunks = sorted(tmp_path.glob("chunk-*.npz"))
    assert len(chunks) == 2
    chunks[1].unlink()  # as if stopped after the first chunk
    again = atlas(vehicle, [10.0], kp, KD, chunk_pairs=2, checkpoint=tmp_path, resume=True, **PATH)
    assert again.extra["chunks"]["chunks_reused"] == 1 and again.extra["chunks"]["chunks_computed"] == 1
    assert np.array_equal(again.ki, first.ki) and np.array_equal(again.ki[:, :2], reference.ki)
    assert np.array_equal(again.period_ticks, reference.period_ticks)


def test_periodic_atlas_on_dask_equals_the_local_run(vehicle, reference):
    distributed = pytest.importorskip("distributed", reason="the dask extra is not installed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        a = atlas(vehicle, [10.0], KP, KD, chunk_pairs=1, client=client, **PATH)
    assert np.array_equal(a.ki, reference.ki) and np.array_equal(a.residual, reference.residual)
    assert a.extra["chunks"]["scheduler"] not in (None, "local")


def test_simulated_bisection_on_the_path_agrees_with_the_floquet_cell(reference):
    v = verify_cells(reference, cells=[(0, 1, 0, 1, "test")], duration=4.0)
    row = v.rows[0]
    assert row["duration_s"] >= 4 * reference.period_ticks[0] / 1000.0 - 1e-9  # whole periods, at least four
    assert row["status"] == "ok" and abs(row["difference"]) < 0.01, row


def _cli(capsys, *args):
    code = main(["atlas", "--vehicle", "paper-x", "--plant", "analytic", *args])
    return code, capsys.readouterr()


@pytest.mark.parametrize("args, name", [
    (["--trajectory", "lissajous", "--tilts", "10"], "--tilts"),
    (["--peak-tilts", "10"], "--peak-tilts"),
    (["--processes", "2"], "--processes"),
    (["--trajectory", "lissajous", "--peak-tilts", "0"], "--peak-tilts"),
    (["--trajectory", "lissajous", "--resume", "--no-files"], "--resume"),
    (["--trajectory", "lemniscate", "--peak-tilts", "20", "--radius", "1"], "--peak-tilts"),
])
def test_atlas_refuses_the_other_atlas_options_and_unflyable_paths_before_any_work(capsys, tmp_path, args, name):
    code, out = _cli(capsys, *args, "--no-files")
    assert code == 2 and name in out.err and out.err.count("\n") == 1, out.err


def test_atlas_command_on_a_path_reports_its_period_residuals_and_tuning(capsys):
    code, out = _cli(capsys, "--trajectory", "lissajous", "--peak-tilts", "10", "--radius", "0.2", "--kp-range",
                     "400", "400", "1", "--kd-range", "40", "40", "1", "--processes", "1", "--json", "--no-files")
    assert code == 0, out.err
    d = json.loads(out.out)
    assert d["trajectory"] == "lissajous" and d["size_m"] == 0.2 and d["period_ticks"][0] > 0
    assert d["orbit_residual"]["el"][0][0][0] < 1e-10
    row = d["per_tilt"][0]
    assert row["el_no_stable_where_pd_margin_below_tilt"] is None  # the helix's rule, not defined on a path
    tuning = row["reference_tuning"]
    assert tuning["tuned_on"] == "the helix of the same tilt and size" and tuning["penalty"] is not None


def test_ctrl_c_keeps_the_chunks_and_resume_finishes_the_atlas(capsys, monkeypatch, tmp_path):
    import sweeps.atlas_periodic as ap

    real = ap.chunk_task

    def stop_at_second(job, i, progress=None):
        if i == 1:
            raise KeyboardInterrupt
        return real(job, i, progress)

    args = ["--trajectory", "lissajous", "--peak-tilts", "10", "--radius", "0.2", "--kp-range", "300", "600", "2",
            "--kd-range", "30", "30", "1", "--chunk-pairs", "1", "--processes", "1", "--out", str(tmp_path), "--json"]
    monkeypatch.setattr(ap, "chunk_task", stop_at_second)
    code, out = _cli(capsys, *args)
    assert code == 130 and "--resume" in out.err, out.err
    assert len(list((tmp_path / "chunks").glob("chunk-*.npz"))) == 1 and not (tmp_path / "summary.json").exists()
    monkeypatch.setattr(ap, "chunk_task", real)
    code, out = _cli(capsys, *args, "--resume")
    assert code == 0, out.err
    d = json.loads(out.out)
    assert d["chunks"]["chunks_reused"] == 1 and d["chunks"]["chunks_computed"] == 1
    assert (tmp_path / "summary.json").exists() and (tmp_path / "atlas.npz").exists()
