"""The benchmark harness on a tiny configuration: its files, their schema and their sanity.

One object, two strategies, one seed, 3 + 3 probes and a 40-point evaluation set, so the
harness cannot rot unnoticed (issue 8). The run is shared by the tests of this module.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from benchmarks import run
from benchmarks.exploration import map_errors, planner_for, session_direction_options
from benchmarks.raster import raster_section
from benchmarks.speed import estimated_robot_time, travel_fit
from benchmarks.summary import first_at_or_below, headline, material_headline
from benchmarks.truth import ObjectGeometry, probe_direction
from hardprobe.planning import TwoLayerGpPlanner
from hardprobe.planning.synthetic import SyntheticSteak

NUM1, NUM2 = 3, 3


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    argv = [
        "--quick",
        "--objects",
        "cooked_steak",
        "--strategies",
        "paper",
        "random",
        "--seeds",
        "1",
        "--num1",
        str(NUM1),
        "--num2",
        str(NUM2),
        "--spacing",
        "0.02",
        "--max-eval-points",
        "40",
        "--workers",
        "1",
        "--backend",
        "processes",
        "--out",
        str(out / "results"),
        "--cache",
        str(out / "cache"),
        "--markdown",
        str(out / "BENCHMARKS.md"),
    ]
    assert run.main(argv) == 0
    files = {k: json.loads((out / "results" / f"{k}.json").read_text()) for k in run_files()}
    return out, files


def run_files() -> tuple[str, ...]:
    return ("run", "accuracy", "geometry", "speed", "raw_vs_cooked")


def test_report_section_6_says_none_without_a_screening_md(tiny):
    out, _ = tiny
    text = (out / "BENCHMARKS.md").read_text()
    assert "## 6. Screening runs" in text and text.rstrip().endswith("None.")


def test_run_names_machine_command_and_settings(tiny):
    _, files = tiny
    r = files["run"]
    assert "cores" in r["machine"] and r["command"].startswith("python -m benchmarks.run")
    assert r["settings"]["num1"] == NUM1 and r["settings"]["objects"] == ["cooked_steak"]
    assert r["wall_time_s"] > 0


def test_accuracy_schema_and_values(tiny):
    _, files = tiny
    a = files["accuracy"]
    assert a["seeds"] == [0] and a["strategies"] == ["paper", "random"]
    assert 0 < a["evaluation_points"]["cooked_steak"] <= 40
    low, high = a["true_hardness_range"]["cooked_steak"]
    assert 0 < low < high
    for s in ("paper", "random"):
        c = a["curves"]["cooked_steak"][s]
        assert len(c["nrmse_mean"]) == len(c["spearman_mean"]) == NUM1 + NUM2
        assert all(e is None or e >= 0 for e in c["nrmse_mean"])
        assert all(r is None or -1 <= r <= 1 for r in c["spearman_mean"])
        assert c["nrmse_mean"][-1] is not None
        h = a["headline"]["cooked_steak"][s]
        assert set(h) >= {"nrmse_at_20", "nrmse_at_40", "probes_to_target", "auc_vs_random"}
        assert h["nrmse_at_20"] is None  # the budget is 6 probes
        (record,) = a["records"]
        probes = record["strategies"][s]
        assert len(probes["targets"]) == len(probes["step_s"]) == NUM1 + NUM2
        assert sum(probes["statuses"].values()) == NUM1 + NUM2
        assert [t[3] for t in probes["targets"][:NUM1]] == ["z-"] * NUM1
    assert a["headline"]["cooked_steak"]["random"]["auc_vs_random"] == pytest.approx(1.0)
    bands = a["bands"]["cooked_steak"]
    assert (
        bands["material"] + bands["edge"] + bands["seam"] == a["evaluation_points"]["cooked_steak"]
    )
    m = a["material"]["cooked_steak"]["random"]
    assert m["vs_random"] == pytest.approx(1.0) and m["material_at_20"] is None


def test_geometry_speed_rvc_schema(tiny):
    out, files = tiny
    g = files["geometry"]["objects"]["cooked_steak"]
    # The camera cloud is within a few mm of the true surface, and GP1 is better than raw.
    assert 0 < g["raw"]["top_height_rmse_m"] < 0.005
    assert 0 < g["raw"]["lateral_rmse_m"] < 0.005
    assert g["raw"]["gp1_before_probes_height_rmse_m"] < g["raw"]["top_height_rmse_m"]
    for s in ("paper", "random"):
        assert 0 < g[s]["refined_top_height_rmse_m"] < 0.005
    speed = files["speed"]
    assert speed["session"] is None and "session" in speed["note"]
    step = speed["planner_step"]["cooked_steak"]
    assert step["cloud_points"] > 1000 and 0 < step["paper"]["median_s"] < 5
    assert files["raw_vs_cooked"]["reports"] == []
    text = (out / "BENCHMARKS.md").read_text()
    assert "machine:" in text and "command:" in text and "| cooked_steak | paper |" in text
    assert "material NRMSE @40" in text and "## 5. Real data" in text
    assert (out / "results" / "accuracy_cooked_steak.png").stat().st_size > 10_000


def test_planner_copy_matches_a_fresh_planner():
    steak = SyntheticSteak()
    cloud = steak.sample(400, noise=0.002, seed=0)
    options = {"facet_tolerance": 0.006, **session_direction_options()}
    base = TwoLayerGpPlanner(cloud, 3, 4, "paper", 2, direction_options=options)
    copied = planner_for(base, "travel")
    fresh = TwoLayerGpPlanner(cloud, 3, 4, "travel", 2, direction_options=options)
    for _ in range(7):
        a, b = copied.next_target(), fresh.next_target()
        assert (a.phase, a.direction) == (b.phase, b.direction)
        np.testing.assert_allclose(a.point, b.point)
        copied.add_measurement(steak.answer(a))
        fresh.add_measurement(steak.answer(b))
    assert copied.done and fresh.done
    with pytest.raises(ValueError, match="not proposed"):
        planner_for(copied, "grid")
    with pytest.raises(ValueError, match="unknown strategy"):
        planner_for(base, "best")


def test_map_errors_and_first_crossing():
    truth = np.array([1.0, 2.0, 3.0, 5.0])
    assert map_errors(truth, truth) == (0.0, pytest.approx(1.0))
    nrmse, rho = map_errors(truth + 0.4, truth)
    assert nrmse == pytest.approx(0.1) and rho == pytest.approx(1.0)
    assert map_errors(truth[::-1], truth)[1] == pytest.approx(-1.0)
    with pytest.raises(ValueError, match="constant"):
        map_errors(truth, np.ones(4))
    assert first_at_or_below(np.array([0.5, 0.2, 0.1, 0.3]), 0.15) == 3
    assert first_at_or_below(np.array([0.5, 0.2]), 0.15) is None


def test_true_surface_of_the_raw_steak():
    geometry = ObjectGeometry("raw_steak")  # 13 x 10.5 x 2.5 cm, two boxes
    heights = geometry.top_height(np.array([[0.0, 0.0], [0.0, 0.045], [0.2, 0.0]]))
    np.testing.assert_allclose(heights[:2], 0.025, atol=1e-6)
    assert np.isnan(heights[2])
    np.testing.assert_allclose(geometry.distance(np.array([[0.07, 0.0, 0.01]])), 0.005, atol=1e-9)
    points, normals = geometry.surface_samples(0.01)
    assert np.all(np.abs(geometry.signed_distance(points)) < 1e-9)
    assert not np.any(np.isclose(points[:, 1], 0.0325) & np.isclose(np.abs(normals[:, 1]), 1))
    assert probe_direction(np.array([0.0, 0.0, 1.0])) == "z-"
    assert probe_direction(np.array([1.0, 0.0, 0.0])) == "x-"
    assert probe_direction(np.array([0.0, 0.0, -1.0])) is None


def test_travel_fit_recovers_a_linear_model():
    rng = np.random.default_rng(0)
    points = rng.uniform(-0.05, 0.05, (12, 3))
    directions = ["z-", "z-", "x-"] * 4
    records = []
    for i, (p, d) in enumerate(zip(points, directions, strict=True)):
        leg = 0.0 if i == 0 else float(np.linalg.norm(p - points[i - 1]))
        change = i > 0 and d != directions[i - 1]
        records.append(
            {
                "target": p.tolist(),
                "direction": d,
                "time_travel_s": 1.0 + 20.0 * leg + 0.5 * change,
                "time_press_s": 2.0,
            }
        )
    model = travel_fit(records)
    assert model["intercept_s"] == pytest.approx(1.0)
    assert model["per_metre_s"] == pytest.approx(20.0)
    assert model["other_phases_per_probe_s"] == pytest.approx(2.0)
    targets = [[*r["target"], r["direction"]] for r in records]
    expected = sum(r["time_travel_s"] for r in records[1:]) + 2.0 * len(records)
    assert estimated_robot_time(model, targets) == pytest.approx(expected)


def _known_record(seed, paper, random):
    def strategy(curve, rho):
        return {
            "nrmse": curve,
            "spearman": [rho] * 40,
            "material_nrmse": [None] + [0.5 * c for c in curve[1:]],
            "material_log_rmse": [0.1] * 40,
            "edge_nrmse": [0.3] * 40,
            "seam_nrmse": [None] * 40,
            "region_nrmse": {"a": [0.5 * c for c in curve], "b": [None] * 40},
            "localisation": None,
        }

    return {
        "object": "o",
        "seed": seed,
        "bands": {"regions": ["a", "b"]},
        "strategies": {"paper": strategy(paper, 0.5), "random": strategy(random, 0.2)},
    }


def test_material_headline_of_known_curves():
    falling = list(np.linspace(0.5, 0.1, 40))
    records = [_known_record(0, falling, [0.4] * 40), _known_record(1, falling, [0.2] * 40)]
    h = material_headline(records, "o", ["paper", "random"])
    assert h["paper"]["material_at_40"]["mean"] == pytest.approx(0.05)
    assert h["paper"]["material_at_40"]["std"] == pytest.approx(0.0)
    assert h["random"]["material_at_40"]["mean"] == pytest.approx(0.15)
    assert h["paper"]["vs_random"] == pytest.approx(0.05 / 0.15)
    # paper's mean material curve 0.5 * falling first reaches 0.15 at falling <= 0.3: probe 21
    assert h["paper"]["probes_to_random_final"] == 1 + int(np.argmax(np.array(falling) <= 0.3))
    assert h["paper"]["region_final"] == {"a": pytest.approx(0.05), "b": None}
    assert h["paper"]["seam_nrmse_final"]["mean"] is None
    assert h["paper"]["edge_nrmse_final"]["mean"] == pytest.approx(0.3)
    assert h["paper"]["localisation"] is None


def test_material_bands_of_the_raw_steak():
    """Top points on the lean/fat seam (y = 32.5 mm) and near the outer rim are bands; the
    middle of each face is material, in the region it lies on."""
    geometry = ObjectGeometry("raw_steak")
    points = np.array(
        [
            [0.0, 0.0, 0.025],
            [0.0, 0.030, 0.025],
            [0.0, 0.036, 0.025],
            [0.062, 0.0, 0.025],
            [0.0, 0.048, 0.025],
            [0.0, -0.0525, 0.0125],
        ]
    )
    normals = np.array([[0, 0, 1.0]] * 5 + [[0, -1.0, 0]])
    bands = geometry.material_bands(points, normals, 0.0065)
    names = [geometry.regions[k].name.split("::")[-1] for k in bands.region]
    assert names == ["lean", "lean", "fat_cap", "lean", "fat_cap", "lean"]
    assert bands.material.tolist() == [True, False, False, False, False, True]
    assert bands.seam.tolist() == [False, True, True, False, False, False]
    assert bands.edge.tolist() == [False, False, False, True, True, False]


def test_raster_of_a_synthetic_inclusion(tmp_path):
    """A raster whose reading grows along x: the planner's map from 5 + 15 nearest-probe
    answers is far closer to it than the flat mean, and a malformed file is a one-line error."""
    x, y = np.meshgrid(np.linspace(0, 0.03, 16), np.linspace(0, 0.04, 21))
    reading = 1.0 + 100.0 * x
    path = tmp_path / "raster.csv"
    np.savetxt(
        path,
        np.column_stack([x.ravel(), y.ravel(), reading.ravel()]),
        delimiter=",",
        header="x_m,y_m,reading",
        comments="",
    )
    section = raster_section(path, ["paper", "random"], 1, 5, 15)
    flat = np.sqrt(np.mean((reading - reading.mean()) ** 2)) / 3.0
    assert section["headline"]["paper"]["nrmse_at_end"] < 0.2 * flat
    assert section["headline"]["random"]["vs_random"] == pytest.approx(1.0)
    assert len(section["curves"]["paper"][0]) == 20
    later = raster_section(path, ["paper"], 1, 5, 15, first_seed=1)
    assert (
        later["curves"]["paper"][0]
        == raster_section(path, ["paper"], 2, 5, 15)["curves"]["paper"][1]
    )
    bad = tmp_path / "bad.csv"
    bad.write_text("x_m,y_m,reading\n" + "0,0,-1\n" * 12)
    with pytest.raises(SystemExit, match="readings must be finite and > 0"):
        raster_section(bad, ["paper"], 1, 2, 2)


def test_headline_numbers_of_known_curves():
    record = _known_record

    falling = list(np.linspace(0.5, 0.1, 40))
    records = [
        record(0, falling, [0.4] * 40),
        record(1, [0.2] * 19 + [50.0] + [0.2] * 20, [0.4] * 40),
    ]
    h = headline(records, "o", ["paper", "random"])
    assert h["paper"]["nrmse_at_20"]["mean"] == pytest.approx((falling[19] + 50.0) / 2)
    assert h["paper"]["nrmse_at_20"]["median"] == pytest.approx((falling[19] + 50.0) / 2)
    assert h["paper"]["nrmse_at_40"]["mean"] == pytest.approx((0.1 + 0.2) / 2)
    assert h["paper"]["seeds_diverged"] == 1 and h["random"]["seeds_diverged"] == 0
    assert h["paper"]["seeds_reaching_target"] == 1
    assert h["random"]["probes_to_target"] is None
    assert h["random"]["auc_vs_random"] == pytest.approx(1.0)
    assert h["paper"]["auc_vs_random"] > 1.0  # the diverged seed dominates the mean curve


def test_iterate_reads_planner_options_and_tabulates_the_headline(tmp_path):
    """benchmarks.iterate: KEY=VALUE options become planner keyword arguments (literals
    parsed), its table shows the material numbers, and run.py copies its Markdown into
    section 6."""
    from benchmarks import iterate

    args = iterate.parse_args(["--option", "hardness_kernel=matern52", "--option", "spacing=0.004"])
    assert dict(args.option) == {"hardness_kernel": "matern52", "spacing": 0.004}
    with pytest.raises(SystemExit):
        iterate.parse_args(["--option", "no_equals_sign"])
    assert iterate.parse_args([]).first_seed == 0
    assert iterate.parse_args(["--first-seed", "5"]).first_seed == 5
    with pytest.raises(SystemExit):
        iterate.parse_args(["--first-seed", "-1"])
    falling = list(np.linspace(0.5, 0.1, 40))
    records = [_known_record(0, falling, [0.4] * 40), _known_record(1, falling, [0.2] * 40)]
    text = iterate.table(
        {"o": material_headline(records, "o", ["paper", "random"])}, ["paper", "random"]
    )
    assert "| o | paper | " in text and "| 0.050 | 0.33 |" in text
    assert "| o | random | " in text and "| 0.150 | 1.00 |" in text
