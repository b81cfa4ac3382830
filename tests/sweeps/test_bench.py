"""``fbl bench --quick``: a smoke run at tiny sizes; checks the report's keys and shapes, never its timings."""

from __future__ import annotations

import json

import pytest

from fbl.cli import main

pytestmark = [pytest.mark.slow]


@pytest.mark.parametrize("mujoco", [False, True])
def test_bench_quick_json_has_the_documented_keys(mujoco, capsys):
    if mujoco:
        pytest.importorskip("mujoco.batch")
    argv = ["bench", "--quick", "--json", "--quiet", "--batch-sizes", "1", "6", "--work", "60",
            "--sweep-ki", "2", "--sweep-duration", "0.05"]
    argv += ["--fig3-duration", "0.05"] if mujoco else ["--no-mujoco"]
    assert main(argv) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["batch_sizes"] == [1, 6]
    for key in ("mujoco_raw", "mujoco_closed_loop", "mujoco_lumped_raw", "mujoco_lumped_closed_loop",
                "analytic_closed_loop", "analytic_rotors_closed_loop"):
        assert len(r["steps_per_s"][key]) == 2
    for key in ("mujoco_closed_loop", "mujoco_lumped_closed_loop", "analytic_closed_loop"):
        assert len(r["ratio_to_raw"][key]) == 2
    assert all(v > 0 for v in r["steps_per_s"]["analytic_closed_loop"])
    assert all(v > 0 for v in r["steps_per_s"]["analytic_rotors_closed_loop"])
    assert all(v > 0 for v in r["extra"]["analytic_rotors_to_analytic"])
    fig3 = ("fig3_process_wall_s", "fig3_physics_floor_s", "import_floor_s", "fig3_to_floors")
    if mujoco:
        for key in ("mujoco_raw", "mujoco_lumped_raw"):
            assert all(v > 0 for v in r["steps_per_s"][key])
        for key in ("mujoco_closed_loop", "mujoco_lumped_closed_loop"):
            assert all(v > 0 for v in r["ratio_to_raw"][key])
        assert r["sweep_wall_s"]["mujoco"] > 0
        assert all(r["extra"][k] > 0 for k in fig3)
        assert r["meets"]["fig3_to_floors"] in (True, False)
        fly = ("fly_process_wall_s", "fly_no_files_wall_s", "fly_physics_floor_s", "fly_import_floor_s",
               "fly_kernel_floor_s", "fly_to_floors", "fly_to_kernel_floor")
        assert all(r["extra"][k] > 0 for k in fly) and r["meets"]["fly_to_floors"] in (True, False)
    else:
        assert r["steps_per_s"]["mujoco_raw"] == [None, None] and r["sweep_wall_s"]["mujoco"] is None
        assert all(r["extra"][k] is None for k in fig3)
        assert r["extra"]["fly_process_wall_s"] is None and r["meets"]["fly_to_floors"] is None
    assert set(r["sweep_wall_s"]) == {"analytic", "mujoco"} and r["sweep_wall_s"]["analytic"] > 0
    assert len(r["extra"]["analytic_closed_loop_pretabulated"]) == 2 and r["extra"]["reference_us_per_tick"] > 0
    # the atlas on both linearised plants (--quick: 4 tilts x 2 x 2 gains x 2 compensations)
    assert set(r["extra"]["atlas_wall_s"]) == {"analytic", "analytic-rotors"} and r["extra"]["atlas_cells"] == 32
    assert all(v > 0 for v in r["extra"]["atlas_wall_s"].values())
    assert r["peak_memory_mib"] > 0
    assert isinstance(r["cpu"], str) and r["cpu"]
    assert isinstance(r["threads"], int) and r["threads"] >= 1
    assert set(r["meets"]) == {"mujoco_ratio_at_256", "mujoco_ratio_at_1", "mujoco_ratio_at_6_and_more",
                               "analytic_rotors_to_analytic", "fig3_to_floors", "fly_to_floors",
                               "analytic_steps_per_s_at_256",
                               "sweep_wall_s_analytic", "sweep_wall_s_mujoco", "peak_memory_mib",
                               "cold_start_s_fig3", "cold_to_warm_atlas_fly"}
    assert r["meets"]["cold_start_s_fig3"] is None and "cold_start_s" not in r["extra"]  # --quick: not timed


def test_bench_text_report(capsys):
    assert main(["bench", "--quick", "--quiet", "--no-mujoco", "--batch-sizes", "2", "--work", "20",
                 "--sweep-ki", "0"]) == 0
    out = capsys.readouterr().out
    assert "analytic loop" in out and "peak memory" in out


def test_the_bench_measures_one_floquet_boundary_on_the_figure_eight_it_names():
    """fbl bench's Floquet item: the boundaries it times are those of the figure-eight it names (period in whole
    ticks, at least two orbits per boundary: both ends of a bracket are evaluated points)."""
    from fbl.dynamics.presets import preset
    from sweeps.bench import bench_floquet
    from trajectories.registry import TrajectorySpec

    out = bench_floquet(preset("paper-x"))
    spec = TrajectorySpec(name="lissajous", radius=0.2, peak_tilt=10.0)
    assert out["floquet_period_ticks"] == round(spec.period * 1000)
    assert out["floquet_orbits_per_cell"] >= 2
    assert set(out) == {"floquet_cell_s", "floquet_period_ticks", "floquet_orbits_per_cell",
                        "floquet_us_per_cell_tick"}
