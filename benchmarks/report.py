"""The human-readable outputs of a run: the tables (Markdown, also printed) and the figures.

Every table and figure names the machine and the command that produced it.

Length: ~430 lines because it holds every table and figure of BENCHMARKS.md, one function each.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after selecting the headless backend)
import numpy as np  # noqa: E402

from benchmarks.summary import HEADLINE_PROBES, TARGET_NRMSE  # noqa: E402


def _f(x, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _auc(x) -> str:
    return "-" if x is None else _g(x, 2)


def _ms(x) -> str:
    return "-" if x is None else f"{1e3 * x:.2f}"


def _pm(entry: dict | None, digits: int = 3) -> str:
    if entry is None or entry["mean"] is None:
        return "-"
    std, median = entry["std"], entry.get("median")
    text = _g(entry["mean"], digits) + ("" if std is None else f" ± {_g(std, digits)}")
    return text + ("" if median is None else f" (med {median:.{digits}f})")


def _g(x: float, digits: int) -> str:
    """Fixed point, or 3 significant digits with an exponent for huge values."""
    return f"{x:.{digits}f}" if abs(x) < 1e3 else f"{x:.2e}"


def accuracy_table(accuracy: dict) -> list[str]:
    """Markdown rows of the headline numbers, one row per object and strategy."""
    a, b = HEADLINE_PROBES
    lines = [
        f"| object | strategy | NRMSE @{a} | NRMSE @{b} | rho @{a} | rho @{b} | "
        f"probes to NRMSE {TARGET_NRMSE} (seeds) | AUC / random | diverged seeds |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, by_strategy in accuracy["headline"].items():
        for s, h in by_strategy.items():
            reach = h["probes_to_target"]
            reach_text = (
                f"{reach if reach is not None else 'not reached'} "
                f"({h['seeds_reaching_target']}/{len(accuracy['seeds'])})"
            )
            lines.append(
                f"| {name} | {s} | {_pm(h[f'nrmse_at_{a}'])} | {_pm(h[f'nrmse_at_{b}'])} | "
                f"{_pm(h[f'spearman_at_{a}'], 2)} | {_pm(h[f'spearman_at_{b}'], 2)} | "
                f"{reach_text} | {_auc(h['auc_vs_random'])} | {h['seeds_diverged']} |"
            )
    return lines


def _ms_pm(entry: dict | None) -> str:
    if entry is None or entry["mean"] is None:
        return "-"
    return f"{entry['mean']:.3f}" + ("" if entry["std"] is None else f" ± {entry['std']:.3f}")


def material_table(accuracy: dict) -> list[str]:
    """Markdown rows of the material headline, one row per object and strategy."""
    a, b = HEADLINE_PROBES
    lines = [
        f"| object | strategy | material NRMSE @{a} | material NRMSE @{b} | / random @{b} | "
        f"probes to random's @{b} | material log-RMSE @{b} | edge band @{b} | seam band @{b} "
        f"| whole set @{b} | rho @{b} |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, by_strategy in accuracy["material"].items():
        for s, h in by_strategy.items():
            ratio = "-" if h["vs_random"] is None else f"{h['vs_random']:.2f}"
            reach = h["probes_to_random_final"]
            lines.append(
                f"| {name} | {s} | {_ms_pm(h[f'material_at_{a}'])} | "
                f"{_ms_pm(h[f'material_at_{b}'])} | {ratio} | "
                f"{'not reached' if reach is None else reach} | "
                f"{_ms_pm(h['material_log_rmse_final'])} | {_ms_pm(h['edge_nrmse_final'])} | "
                f"{_ms_pm(h['seam_nrmse_final'])} | {_ms_pm(h['nrmse_final'])} | "
                f"{_ms_pm(h['spearman_final'])} |"
            )
    return lines


def region_table(accuracy: dict) -> list[str]:
    """Markdown rows of each region's material NRMSE after the last probe (mean over seeds)."""
    lines = ["| object | strategy | material NRMSE per region (material points) |", "|---|---|---|"]
    for name, by_strategy in accuracy["material"].items():
        counts = accuracy["bands"][name]
        for s, h in by_strategy.items():
            cells = ", ".join(
                f"{region} {_f(v)} ({counts['region_points'].get(region, 0)})"
                for region, v in h["region_final"].items()
            )
            lines.append(f"| {name} | {s} | {cells} |")
    return lines


def localisation_table(accuracy: dict) -> list[str]:
    """Markdown rows of the inclusion localisation (objects with inclusions only)."""
    lines = [
        "| object | strategy | hard-region IoU | inclusion (radius, depth): mean distance centre "
        "to nearest hard peak, seeds found within 5 mm |",
        "|---|---|---|---|",
    ]
    rows = 0
    for name, by_strategy in accuracy["material"].items():
        for s, h in by_strategy.items():
            loc = h["localisation"]
            if loc is None:
                continue
            cells = "; ".join(
                f"{k} (r {1e3 * v['radius_m']:.0f}, d {1e3 * v['depth_m']:.0f} mm): "
                + (
                    "no peak"
                    if v["peak_distance_mean_m"] is None
                    else f"{1e3 * v['peak_distance_mean_m']:.1f} mm"
                )
                + f", {v['found']}/{v['seeds']}"
                for k, v in loc["inclusions"].items()
            )
            lines.append(f"| {name} | {s} | {_f(loc['iou_mean'], 2)} | {cells} |")
            rows += 1
    return lines if rows else ["No object of this run has inclusions."]


def raster_lines(raster: dict | None) -> list[str]:
    """Markdown of the real-raster section."""
    if raster is None:
        return ["Skipped: pass `--raster PATH` (a CSV of x_m,y_m,reading)."]
    lines = [
        f"Raster `{raster['path']}`: {raster['probes']} real probes; the planner runs "
        f"{raster['num1']} + {raster['num2']} probes, each answered by the nearest real probe, "
        f"edge inset 0, {raster['seeds']} seeds. NRMSE over all real probes, RMSE / (max - min "
        "reading)."
        + (f" Computed on its own by `{raster['command']}`." if raster.get("command") else "")
        + (
            f" It took {raster['wall_time_s']:.0f} s, load {raster['load_average']:.1f}."
            if raster.get("wall_time_s") is not None
            else ""
        ),
        "",
        f"| strategy | NRMSE @20 | NRMSE @{raster['num1'] + raster['num2']} | / random | "
        "probes to random's final |",
        "|---|---|---|---|---|",
    ]
    for s, h in raster["headline"].items():
        ratio = "-" if h["vs_random"] is None else f"{h['vs_random']:.2f}"
        reach = h["probes_to_random_final"]
        lines.append(
            f"| {s} | {_f(h['nrmse_at_20'])} | {h['nrmse_at_end']:.3f} ± {h['std_at_end']:.3f} | "
            f"{ratio} | {'not reached' if reach is None else reach} |"
        )
    return lines


def geometry_table(geometry: dict) -> list[str]:
    """Markdown rows of the geometry errors (mm), mean over seeds."""

    def mm(x) -> str:
        return "-" if x is None else f"{1e3 * x:.2f}"

    lines = [
        "| object | strategy | top: raw cloud | top: GP1 before probes | top: GP1 after phase 1 "
        "| top: refined cloud | lateral: raw | lateral: refined | probed lateral pts: raw -> "
        "refined (count) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, g in geometry["objects"].items():
        raw = g["raw"]
        for s, e in g.items():
            if s == "raw":
                continue
            probed = (
                "-"
                if e["probed_lateral_rmse_m"] is None
                else f"{mm(e['probed_lateral_raw_rmse_m'])} -> {mm(e['probed_lateral_rmse_m'])} "
                f"({e['probed_lateral_points']:.1f})"
            )
            lines.append(
                f"| {name} | {s} | {mm(raw['top_height_rmse_m'])} | "
                f"{mm(raw['gp1_before_probes_height_rmse_m'])} | "
                f"{mm(e['gp1_after_phase1_height_rmse_m'])} | "
                f"{mm(e['refined_top_height_rmse_m'])} | {mm(raw['lateral_rmse_m'])} | "
                f"{mm(e['refined_lateral_rmse_m'])} | {probed} |"
            )
    return lines


def speed_lines(speed: dict) -> list[str]:
    """Markdown of the session's speed, the planner step times and the robot-time estimate."""
    lines = []
    session = speed.get("session")
    if session is None:
        lines.append(f"No session folder given ({speed['note']}).")
    else:
        ph = session["phase_mean_s"]
        lines += [
            f"Session `{session['folder']}`: {session['object']}, strategy "
            f"{session['strategy']}, seed {session['seed']}, {session['probes']} probes "
            f"({session['statuses']}), cloud {session['cloud_points']} points.",
            "",
            "| wall s | robot s | real-time factor | wall s/probe | robot s/probe | "
            "travel | tare | approach | press | retract |",
            "|---|---|---|---|---|---|---|---|---|---|",
            f"| {session['wall_time_s']:.0f} | {session['robot_time_s']:.1f} | "
            f"{_f(session['real_time_factor'], 3)} | {session['wall_per_probe_s']:.1f} | "
            f"{session['robot_per_probe_s']:.2f} | {ph['travel']:.2f} | {ph['tare']:.2f} | "
            f"{ph['approach']:.2f} | {ph['press']:.2f} | {ph['retract']:.2f} |",
            "",
            "Phase columns: mean robot time per probe (s).",
        ]
    lines += [
        "",
        "Planner step (`add_measurement` + `next_target`, timed directly in the accuracy "
        "runs, median over all steps of all seeds; the p95 in brackets):",
        "",
        "| object | cloud points | " + " | ".join(speed["strategies"]) + " |",
        "|---|---|" + "---|" * len(speed["strategies"]),
    ]
    for name, row in speed["planner_step"].items():
        cells = [
            f"{_ms(row[s]['median_s'])} ms ({_ms(row[s]['p95_s'])})" for s in speed["strategies"]
        ]
        lines.append(f"| {name} | {row['cloud_points']} | " + " | ".join(cells) + " |")
    estimate = speed.get("robot_time_estimate")
    if estimate:
        fit = estimate["model"]
        change = fit["direction_change_s"]
        lines += [
            "",
            "Estimated robot time per strategy (a model fitted on the session, not simulated: "
            f"travel = {fit['intercept_s']:.2f} s + {fit['per_metre_s']:.1f} s/m x distance"
            + ("" if change is None else f" + {change:.2f} s x direction change")
            + f", rms residual {fit['residual_rms_s']:.2f} s over {fit['legs']} legs; "
            f"other phases {fit['other_phases_per_probe_s']:.2f} s per probe), "
            "with the final NRMSE it achieved (means over seeds):",
            "",
            "| object | strategy | est. robot time s | final NRMSE |",
            "|---|---|---|---|",
        ]
        for name, by_strategy in estimate["objects"].items():
            for s, e in by_strategy.items():
                lines.append(f"| {name} | {s} | {e['robot_time_s']:.0f} | {_f(e['final_nrmse'])} |")
    return lines


def raw_vs_cooked_lines(rvc: dict) -> list[str]:
    """Markdown of the raw-vs-cooked reports and the evaluation sets' ideal ratio."""
    lines = []
    if rvc["reports"]:
        lines += [
            "| seed | probes (raw, cooked) | measured cooked/raw | interval | "
            "ideal at same targets | difference |",
            "|---|---|---|---|---|---|",
        ]
        for r in rvc["reports"]:
            low, high = r["measured_interval"]
            lines.append(
                f"| {r['seed']} | {r['num_probes'][0]}, {r['num_probes'][1]} | "
                f"{r['measured_ratio']:.3f} | "
                f"{low:.3f}-{high:.3f} | {r['ideal_ratio']:.3f} | "
                f"{100 * r['relative_difference']:+.1f} % |"
            )
    else:
        lines.append(f"Skipped: {rvc['note']}")
    if rvc.get("evaluation_set_ratio") is not None:
        lines += [
            "",
            "Ideal-probe median hardness over the evaluation sets: cooked/raw = "
            f"{rvc['evaluation_set_ratio']:.3f}.",
        ]
    return lines


def markdown(
    run: dict,
    accuracy: dict,
    geometry: dict,
    speed: dict,
    rvc: dict,
    figures: Path,
    raster: dict | None = None,
    screening: str | None = None,
) -> str:
    """The whole BENCHMARKS.md; ``figures`` is the results folder relative to it; ``screening``
    the Markdown ``benchmarks.iterate --markdown`` wrote (section 6), if any."""
    settings = accuracy["settings"]
    lines = [
        "# Benchmarks",
        "",
        "Generated by `python -m benchmarks.run`; do not edit by hand.",
        "",
        f"- machine: {run['machine']}",
        f"- command: `{run['command']}`",
        *(
            [f"- report rewritten (section 3 re-read) by: `{run['report_command']}`"]
            if run.get("report_command")
            else []
        ),
        f"- date (UTC): {run['date']}; wall time of the run: {run['wall_time_s']:.0f} s"
        + (f" ({run['backend']}, {run['workers']} workers)" if "backend" in run else ""),
        f"- objects: {', '.join(accuracy['objects'])}; strategies: "
        f"{', '.join(accuracy['strategies'])}",
        f"- seeds: {accuracy['seeds']} (each seed sets the camera noise of T0 and the planner)",
        f"- probes: num1 = {settings['num1']} (GP1, z-) + num2 = {settings['num2']} (GP2); "
        f"evaluation-set spacing {1e3 * settings['spacing']:.1f} mm",
        "",
        "## 1. Hardness-map accuracy per probe",
        "",
        "The arm is **not** simulated here: the planner runs on the object's real segmented "
        "camera cloud (the default scenario's noisy depth frame) and each of its targets is "
        "answered by the ideal probe (`station/ideal_probe.py`: continuous plant, no noise) "
        "at the planner's target and direction, contact point included. Ground truth is the "
        "ideal probe at a set of points sampled on the model's true surface (top faces and "
        "camera-facing sides, outer edges excluded; not the planner's candidates): "
        + ", ".join(f"{k} {v} points" for k, v in accuracy["evaluation_points"].items())
        + ".",
        "",
        "**Headline: the material error.** The points at least the probe's edge inset "
        f"({1e3 * accuracy['edge_inset_m']:.1f} mm, ball radius + press depth) from every free "
        "edge and every internal seam between regions (`benchmarks/truth.py`, "
        "`ObjectGeometry.material_bands`: the face goes on for the inset in every direction and "
        "stays in one region): "
        + ", ".join(
            f"{k} {v['material']} material / {v['edge']} edge / {v['seam']} seam"
            for k, v in accuracy["bands"].items()
        )
        + ". The edge and seam bands are reported beside it, never mixed in. Every NRMSE is "
        "RMSE of the predicted (lognormal median) vs true hardness over the range of the "
        "whole evaluation set's true hardness, so the columns compare. log-RMSE = RMSE of "
        "ln(predicted / true) on the material. Mean ± std over seeds; `/ random` = mean "
        "material NRMSE after the last probe over `random`'s; probes to random's = the probe "
        "count at which the mean material curve first reaches `random`'s final error.",
        "",
        *material_table(accuracy),
        "",
        "Error per region (material points of the region in brackets; a region with none is "
        "all edge or seam, e.g. the bag's 12 mm zip and the cooked steak's 17 mm fat cap):",
        "",
        *region_table(accuracy),
        "",
        "Localisation on objects with inclusions (regions named `inclusion*`): the threshold "
        "is halfway in ln k between the base material's median true hardness and the largest "
        "true hardness (their geometric mean); the map is rastered at 1 mm over the top, its "
        "hard peaks are the maxima of its connected regions above the threshold; IoU of "
        "map-above vs truth-above over the top truth points; after the last probe.",
        "",
        *localisation_table(accuracy),
        "",
        "The previous headline, NRMSE over the whole set (edges and seams included), and rho "
        "(Spearman), with probes to reach NRMSE 0.15 and the AUC of the whole-set curve:",
        "",
        *accuracy_table(accuracy),
        "",
    ]
    for name in accuracy["objects"]:
        lines += [f"![{name}]({(figures / f'accuracy_{name}.png').as_posix()})", ""]
    lines += [
        "## 2. Geometry",
        "",
        "RMSE (mm) against the model's true surface, mean over seeds. Top: height error at "
        "the points' x-y (raw cloud: its top-surface points; GP1: its mean at the evaluation "
        "set's top points; refined: the refined cloud's top rows, unprobed ones at GP1's "
        "mean). Lateral: point-to-surface distance of the non-top rows (all, and the probed "
        "ones before and after refinement). The surface distance is the Drake signed "
        "distance to the union of the model's geometries (it underestimates depth just "
        "inside internal seams).",
        "",
        *geometry_table(geometry),
        "",
        "## 3. Speed of the whole loop",
        "",
        *speed_lines(speed),
        "",
        "## 4. Raw vs cooked",
        "",
        *raw_vs_cooked_lines(rvc),
        "",
        "## 5. Real data: a dense raster palpation",
        "",
        *raster_lines(raster),
        "",
        "## 6. Screening runs (`python -m benchmarks.iterate`)",
        "",
        "Fewer seeds, the same harness (ideal-probe oracle, camera clouds, material metric); "
        "copied from `screening.md` in the results folder, each block with its command, load "
        "and date. Blocks run before the last model change say so.",
        "",
        screening.strip() if screening else "None.",
        "",
    ]
    return "\n".join(lines)


def plot_accuracy(accuracy: dict, name: str, path: Path, run: dict) -> None:
    """NRMSE and rho vs probes for one object, mean ± std bands over seeds."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for s in accuracy["strategies"]:
        c = accuracy["curves"][name][s]
        k = np.arange(1, len(c["nrmse_mean"]) + 1)
        for ax, key in zip(axes, ("material_nrmse", "nrmse", "spearman"), strict=True):
            mean = np.array(c[f"{key}_mean"], dtype=float)
            std = np.array(c[f"{key}_std"], dtype=float)
            (line,) = ax.plot(k, mean, label=s)
            ax.fill_between(k, mean - std, mean + std, color=line.get_color(), alpha=0.15)
    axes[1].axhline(TARGET_NRMSE, color="0.5", lw=0.8, ls="--")
    peaks = [
        np.nanmax(np.array(accuracy["curves"][name][s]["nrmse_mean"], dtype=float))
        for s in accuracy["strategies"]
    ]
    if np.nanmax(peaks) > 5.0:  # a diverged seed: a linear axis would hide the others
        axes[1].set_yscale("log")
    axes[0].set_ylabel("material NRMSE (edges and seams excluded)")
    axes[1].set_ylabel("NRMSE, whole set (RMSE / range of true hardness)")
    axes[2].set_ylabel("Spearman rho, predicted vs true")
    num1 = accuracy["settings"]["num1"]
    for ax in axes:
        ax.set_xlabel("probes")
        ax.axvline(num1 + 0.5, color="0.7", lw=0.8)
        ax.grid(alpha=0.3)
    axes[0].legend()
    seeds = accuracy["seeds"]
    fig.suptitle(
        f"{name}: ideal-probe oracle on the camera cloud, seeds {seeds[0]}..{seeds[-1]} "
        f"({len(seeds)}), mean ± std; phase 2 after the grey line",
        fontsize=10,
    )
    fig.text(
        0.01,
        0.005,
        f"machine: {run['machine']}\ncommand: {run['command']}",
        fontsize=6,
        color="0.4",
        ha="left",
        va="bottom",
        wrap=True,
    )
    fig.tight_layout(rect=(0, 0.06, 1, 0.95))
    fig.savefig(path, dpi=110)
    plt.close(fig)
