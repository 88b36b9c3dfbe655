"""report.json (schema ``hwm-gap/1``), report.md and the PNGs of a diagnosis."""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from hwm_sim.apps.diagnosis.attribution import FAILS, per_channel

SCHEMA = "hwm-gap/2"
LOCALIZATION_LISTED = 100


def _map_entries(target, r: np.ndarray) -> list[dict]:
    """Gap-map entries; order components as amplitude and phase (what an engineer reads)."""
    sim = target.value + r * target.sigma
    by_key = {k: i for i, k in enumerate(target.keys)}
    out, done = [], set()
    for i, (run, regime, ch, feat) in enumerate(target.keys):
        if feat.endswith(("_re", "_im")):
            stem = feat[:-3]
            if (run, regime, ch, stem) in done:
                continue
            done.add((run, regime, ch, stem))
            ire, iim = by_key.get((run, regime, ch, stem + "_re")), by_key.get((run, regime, ch, stem + "_im"))
            c_rig = target.value[ire] + 1j * (target.value[iim] if iim is not None else 0.0)
            c_sim = sim[ire] + 1j * (sim[iim] if iim is not None else 0.0)
            s = max(target.sigma[ire], target.sigma[iim] if iim is not None else 0.0)
            name = stem.replace("runup_1x", "order1")
            out.append({"run": run, "regime": regime, "channel": ch, "feature": name + "_amp",
                        "signed": float((abs(c_sim) - abs(c_rig)) / s), "rig": float(abs(c_rig)),
                        "sim": float(abs(c_sim))})
            if iim is not None:
                dphi = float(np.angle(c_sim * np.conj(c_rig))) if abs(c_rig) and abs(c_sim) else 0.0
                out.append({"run": run, "regime": regime, "channel": ch, "feature": name + "_phase",
                                "signed": float(abs(c_rig) * dphi / s), "rig": float(np.angle(c_rig)),
                                "sim": float(np.angle(c_sim))})
        else:
            out.append({"run": run, "regime": regime, "channel": ch, "feature": feat, "signed": float(r[i]),
                            "rig": float(target.value[i]), "sim": float(sim[i])})
    for e in out:
        e["gap"] = abs(e["signed"])
    return sorted(out, key=lambda e: -e["gap"])


def _params(fit, effect_id) -> tuple[dict, dict]:
    values = fit.values()[effect_id]
    errs = {}
    for (e, q), se in zip(fit.spec.params(), fit.stderr):
        if e.id == effect_id:
            errs[q.name] = float(se)
    return {k: float(v) for k, v in values.items()}, errs


def table_3_2(res) -> list[dict]:
    """Table 3.2 amplitudes (and the other steady statistics) of every test run and channel:
    rig, nominal, calibrated, and each model's % off the rig."""
    t = res.test_all
    nominal = t.value + res.nominal_test_all * t.sigma
    final = t.value + res.final_test_all * t.sigma
    rows = []
    for i, (run, regime, ch, feat) in enumerate(t.keys):
        if not feat.startswith("t32"):
            continue
        rig = float(t.value[i])

        def off(v, rig=rig):
            return 100.0 * (v - rig) / abs(rig) if rig else math.nan
        rows.append({"run": run, "regime": regime, "channel": ch, "statistic": feat[4:], "rig": rig,
                     "nominal": float(nominal[i]), "calibrated": float(final[i]),
                     "nominal_off_pct": off(float(nominal[i])), "calibrated_off_pct": off(float(final[i]))})
    return rows


def _failed(candidate: dict) -> str:
    """The significance tests a report.json candidate fails, as the report words them."""
    return ", ".join(FAILS[k] for k in candidate["fails"])


def build_report(res, loaded, effects: dict, dataset: str, config: str, calibrated: dict | None = None) -> dict:
    """report.json's content from a :class:`~.attribution.Result`."""
    v = res.verdict
    candidates = []
    for s in res.scored:
        params, errs = _params(s.fit, s.name)
        lo, hi = res.bootstrap[s.name]
        candidates.append({
            "effect": s.name, "params": params, "param_stderr": errs,
            "heldout_gap": s.val_gap, "heldout_gap_band": [lo, hi], "cross_validated_gap": s.cv_gap,
            "shrink": (1.0 - s.val_gap / res.baseline.nominal_val_gap if res.baseline.nominal_val_gap
                       else math.nan),
            "gain_over_recalibration": s.gain, "min_gain": s.min_gain, "significant": s.significant,
            "fails": list(s.fails), "at_null": s.at_null,
            "p_value": s.p_adjusted, "p_train": s.p_fit, "p_heldout": s.p_val,
            "fit_gain": s.fit_gain, "model_form_gain": s.model_form_gain, "model_form_bar": s.model_form_bar,
            "model_form_gains": s.model_form_gains.tolist(),
        })
    second = [{"effects": list(s.effects), "heldout_gap": s.val_gap, "cross_validated_gap": s.cv_gap,
               "significant": s.significant, "fails": list(s.fails),
               "p_value": s.p_adjusted, "gain_over_first": s.gain, "min_gain": s.min_gain, "fit_gain": s.fit_gain,
               "model_form_gain": s.model_form_gain, "model_form_bar": s.model_form_bar} for s in res.second]
    recal_params, recal_errs = _params(res.recal_fit, "recalibration")
    nominal_entries = _map_entries(res.map_target, res.nominal_map)
    t = res.test_target
    pc = {name: per_channel(t, t.in_noise_floors(r))
          for name, r in (("before", res.nominal_test), ("recalibrated_only", res.recal_test),
                          ("after", res.final_test))}
    by_effect, refused = _by_effect(v.params), _by_effect(v.indistinct_params)
    split = res.split
    before = v.gap_before
    return {
        "schema": SCHEMA,
        "dataset": dataset, "config": config,
        "runs": {"train": [r.run_id for r in split.train], "heldout": [r.run_id for r in split.test],
                 "fit": [r.run_id for r in split.fit], "validation": [r.run_id for r in split.validation],
                 "test": [r.run_id for r in split.test]},
        "dropped": loaded.dropped, "notes": loaded.notes + res.notes,
        "noise_floor": {
            "method": "scatter of each steady feature over 4 blocks of whole revolutions, at least the "
                      "white-noise standard error (fourth differences), pooled over the training runs by the "
                      "median; run-up features: white-noise error times the channel's steady excess factor",
            "gap_definition": "RMS over features of (sim - rig) / noise floor; 1.0 = indistinguishable from noise",
        },
        "tolerance": {
            "method": f"{res.tolerance.members} perturbed nominal models (hwm_sim.apps.diagnosis.modelform."
                      "TOLERANCE) replayed under every run's conditions; a feature's tolerance is the RMS of "
                      "their deviation from the nominal replay; fits, tests and the verdict weigh residuals by "
                      "sqrt(noise^2 + tolerance^2)",
            "sizes": dataclasses.asdict(res.tolerance.sizes),
            "threshold_test": v.threshold,
            "threshold_definition": "statistic = largest RMS of the residual (noise + tolerance units) over all "
                                    "features and over each channel's; explained when at most the 95th percentile "
                                    "of the statistic over the ensemble members (deviation plus a noise draw, "
                                    "against the other members' tolerance)",
            "covariance": {
                "method": "the model-form gate's metric (candidates' fit_gain, model_form_gains): every elementary "
                          "part tolerance (attachment coordinates, law parameters, inertia products) replayed at one "
                          "standard deviation on the fit runs; C = noise^2 + what they leave of each feature's "
                          "tolerance^2 + A A^T, residuals weighed by C^-1/2 (generalised least squares)",
                "directions": res.whitening.directions,
                "explained": res.whitening.explained,
            },
        },
        "localization": nominal_entries[:LOCALIZATION_LISTED],
        "localization_total": len(nominal_entries),
        "localization_after": _map_entries(res.map_target, res.final_map)[:20],
        "recalibration": {"params": recal_params, "param_stderr": recal_errs, "heldout_gap": v.gap_recalibrated},
        "validation": {"nominal_gap": res.baseline.nominal_val_gap, "recalibrated_gap": res.baseline.recal_val_gap,
                       "recalibrated_cross_validated_gap": res.baseline.recal_cv_gap,
                       "threshold": res.val_threshold},
        "candidates": candidates,
        "second_effect": second,
        "verdict": {
            "status": v.status, "reason": v.reason,
            "effects": v.effects, "ambiguous_with": v.ambiguous_with, "second_ambiguous_with": v.second_ambiguous_with,
            "not_confirmed": v.not_confirmed, "indistinct_from_null": v.indistinct,
            "indistinct_params": refused,
            "null_test": {t.effect: {"chi2": t.chi2, "dof": t.dof, "threshold": t.threshold} for t in v.null_tests},
            "selection_test_gain": v.selection_test_gain, "second_test_gain": v.second_test_gain,
            "params": {e: d["params"] for e, d in by_effect.items()},
            "param_stderr": {e: d["stderr"] for e, d in by_effect.items()},
            "param_stderr_parts": {e: d["parts"] for e, d in by_effect.items()},
            "param_interval": {e: d["interval"] for e, d in by_effect.items()},
            "at_bound": [{"effect": q.effect, "param": q.name, "bound": q.at_bound, "value": q.value}
                         for q in v.params if q.at_bound],
            "heldout_gap_before": before, "heldout_gap_after": v.gap_after,
            "heldout_gap_recalibrated_only": v.gap_recalibrated,
            "shrink": 1.0 - v.gap_after / before if before else math.nan,
            "shrink_recalibrated_only": 1.0 - v.gap_recalibrated / before if before else math.nan,
            "tolerance_gap_recalibrated_only": v.tolerance_gap_recalibrated,
            "tolerance_gap_after": v.tolerance_gap_after,
            "statistic_recalibrated_only": v.statistic_recalibrated, "statistic_after": v.statistic_after,
            "tolerance_threshold": v.threshold,
            "residual": v.residual,
            "per_channel": {ch: {k: pc[k][ch] for k in pc} for ch in sorted(pc["before"])},
            "table_3_2": table_3_2(res),
        },
        "calibrated_model": calibrated or {},
        "effects_library": [effects[k].describe() for k in sorted(effects)],
        "cost": {"seconds": res.seconds, "simulations": res.simulations},
    }


def _by_effect(params) -> dict[str, dict]:
    """Named parameters grouped by effect: values, standard errors and their parts, intervals."""
    out: dict[str, dict] = {}
    for q in params:
        d = out.setdefault(q.effect, {"params": {}, "stderr": {}, "interval": {}, "parts": {}})
        d["params"][q.name], d["stderr"][q.name], d["interval"][q.name] = q.value, q.stderr, list(q.interval)
        d["parts"][q.name] = {"fit": q.stderr_fit, "runs": q.stderr_runs, "model_form": q.stderr_model_form}
    return out


def _fmt(v: float) -> str:
    return "nan" if v is None or not math.isfinite(v) else f"{v:.3g}"


def report_md(rep: dict, plots: list[str]) -> str:
    """report.md: the verdict status on the first line, then the evidence."""
    v = rep["verdict"]
    runs = rep["runs"]
    lines = [f"**Verdict: {v['status']}** — {v['reason']}.", "",
             "# Sim-to-real gap diagnosis", "",
             f"Data set `{rep['dataset']}`, config `{rep['config']}`; fit runs {', '.join(runs['fit'])}; "
             f"validation runs {', '.join(runs['validation'])}; test runs {', '.join(runs['test'])} "
             "(no choice used them).", "",
             "Gaps are RMS over features of (sim - rig) / noise floor (1.0 = indistinguishable from noise); "
             "tolerance gaps divide by sqrt(noise^2 + model-form tolerance^2) instead.", "",
             "## Verdict", ""]
    if v["effects"]:
        lines.append(f"**Effects named: {', '.join(v['effects'])}**" +
                     (f" (cannot be told apart on this data from: {', '.join(v['ambiguous_with'])})"
                      if v["ambiguous_with"] else "") +
                     (f" (the second cannot be told apart from: {', '.join(v['second_ambiguous_with'])})"
                      if v["second_ambiguous_with"] else "") +
                     ("; of effects the data cannot tell apart, the one with the fewest parameters is named"
                      if v["ambiguous_with"] or v["second_ambiguous_with"] else "") + ".")
        for e, p in v["params"].items():
            lines.append(f"- `{e}`: " + ", ".join(
                f"{k} = {_fmt(x)} +- {_fmt(v['param_stderr'][e][k])}" for k, x in p.items()))
        for b in v["at_bound"]:
            lines.append(f"- **at a bound**: `{b['effect']}.{b['param']}` = {_fmt(b['value'])} sits at its "
                         f"{'lower' if b['bound'] == 'lo' else 'upper'} bound: the true value may lie beyond")
    if v["indistinct_from_null"]:
        lines.append(f"**Not named**: {', '.join(v['indistinct_from_null'])} won the selection on the training "
                     "runs, but its parameters, taken together with their covariance, stand too near their null: "
                     "the data cannot tell it from no effect.")
        for e, d in v["indistinct_params"].items():
            t = v["null_test"].get(e)
            distance = (f"; distance from the null: chi-square {_fmt(t['chi2'])} on {t['dof']} (told from no effect "
                        f"above {_fmt(t['threshold'])})") if t else ""
            lines.append(f"- `{e}` (not named): " + ", ".join(
                f"{k} = {_fmt(x)} +- {_fmt(d['stderr'][k])} (of which model form {_fmt(d['parts'][k]['model_form'])}"
                f"), interval [{_fmt(d['interval'][k][0])}, {_fmt(d['interval'][k][1])}]"
                for k, x in d["params"].items()) + distance)
    if v["not_confirmed"] and v["effects"]:
        lines.append(f"**Not named**: {', '.join(v['not_confirmed'])} was added on the validation runs, but the "
                     f"test runs do not confirm it beyond {v['effects'][0]} alone (see the reason above).")
    elif v["not_confirmed"]:
        lines.append(f"**No effect named**: {', '.join(v['not_confirmed'])} won on the validation runs but the "
                     "test runs do not confirm it (see the reason above).")
    elif not v["effects"] and not v["indistinct_from_null"]:
        lines.append("**No candidate effect is significant.**")
    lines += ["", "| test runs | gap | shrink | tolerance gap |", "|---|---:|---:|---:|",
              f"| nominal model as configured | {_fmt(v['heldout_gap_before'])} | | |",
              f"| nominal parameters recalibrated only | {_fmt(v['heldout_gap_recalibrated_only'])} | "
              f"{_fmt(v['shrink_recalibrated_only'])} | {_fmt(v['tolerance_gap_recalibrated_only'])} |",
              f"| with the selected effects | {_fmt(v['heldout_gap_after'])} | {_fmt(v['shrink'])} | "
              f"{_fmt(v['tolerance_gap_after'])} |", "",
              f"Explained when the statistic (largest RMS in noise + tolerance units, over all features and per "
              f"channel) is at most {_fmt(v['tolerance_threshold'])}: recalibrated only "
              f"{_fmt(v['statistic_recalibrated_only'])}, with the effects {_fmt(v['statistic_after'])}. "
              "Where the test residual after "
              "the effects lies: " + "; ".join(f"{e['by']} {e['name']} {100 * e['share']:.0f} %"
                                              for e in v["residual"]),
              "", "Per channel (test runs):", "", "| channel | before | recalibrated only | after |",
              "|---|---:|---:|---:|"]
    for ch, g in v["per_channel"].items():
        lines.append(f"| {ch} | {_fmt(g['before'])} | {_fmt(g['recalibrated_only'])} | {_fmt(g['after'])} |")
    amps = [r for r in v["table_3_2"] if r["statistic"] == "amp"]
    if amps:
        lines += ["", "Table 3.2 amplitudes on the test runs (m or N; % off the rig):", "",
                  "| run | channel | rig | nominal | off | calibrated | off |", "|---|---|---:|---:|---:|---:|---:|"]
        for r in amps:
            lines.append(f"| {r['run']} | {r['channel']} | {_fmt(r['rig'])} | {_fmt(r['nominal'])} | "
                         f"{_fmt(r['nominal_off_pct'])} % | {_fmt(r['calibrated'])} | "
                         f"{_fmt(r['calibrated_off_pct'])} % |")
    cal = rep["calibrated_model"]
    if cal:
        lines += ["", f"Calibrated model: `{cal['path']}`" + (
            "; not expressible in a config (replay only): " + "; ".join(cal["not_expressed"])
            if cal["not_expressed"] else "") + "."]
    lines += ["", "## Candidates (fitted on the fit runs with the recalibration, scored on the validation runs, "
              "ranked by the cross-validated gap over every training run)", "",
              "| effect | cross-validated gap | validation tolerance gap (16-84 %) | "
              "gain over recalibration (named from) | "
              "fit-run gain, generalised (model form alone: largest, bar) | p (Holm) | significant | params |",
              "|---|---:|---:|---:|---:|---:|---|---|"]
    for c in rep["candidates"]:
        lo, hi = c["heldout_gap_band"]
        lines.append(f"| {c['effect']} | {_fmt(c['cross_validated_gap'])} | {_fmt(c['heldout_gap'])} "
                     f"({_fmt(lo)}-{_fmt(hi)}) | "
                     f"{_fmt(c['gain_over_recalibration'])} ({_fmt(c['min_gain'])}) | {_fmt(c['fit_gain'])} "
                     f"({_fmt(c['model_form_gain'])}, {_fmt(c['model_form_bar'])}) | "
                     f"{c['p_value']:.2g} | "
                     f"{'yes' if c['significant'] else 'no: ' + _failed(c)} | "
                     + ", ".join(f"{k}={_fmt(x)}" for k, x in c["params"].items()) + " |")
    if rep["second_effect"]:
        lines += ["", "Second effect on top of the first:", ""]
        for s in rep["second_effect"]:
            lines.append(f"- {' + '.join(s['effects'])}: cross-validated gap {_fmt(s['cross_validated_gap'])}, "
                         f"validation tolerance gap {_fmt(s['heldout_gap'])}, "
                         f"fit-run gain {_fmt(s['fit_gain'])} (model form alone up to "
                         f"{_fmt(s['model_form_gain'])}, bar {_fmt(s['model_form_bar'])}), "
                         f"p {s['p_value']:.2g}, " + ("significant" if s["significant"] else "fails on " + _failed(s)))
    lines += ["", f"## Where: the nominal model's gap map (top 15 of {rep['localization_total']})", "",
              "| run | regime | channel | feature | gap | rig | sim |", "|---|---|---|---|---:|---:|---:|"]
    for e in rep["localization"][:15]:
        lines.append(f"| {e['run']} | {e['regime']} | {e['channel']} | {e['feature']} | {_fmt(e['gap'])} | "
                     f"{_fmt(e['rig'])} | {_fmt(e['sim'])} |")
    if rep["dropped"] or rep["notes"]:
        lines += ["", "## Input problems and notes", ""] + [f"- {d}" for d in rep["dropped"] + rep["notes"]]
    lines += ["", "## Plots", ""] + [f"![{Path(p).stem}]({Path(p).name})" for p in plots]
    lines += ["", f"_{rep['cost']['simulations']} simulations, {rep['cost']['seconds']:.1f} s._", ""]
    return "\n".join(lines)


def _group(feature: str) -> str:
    for stem in ("order1", "order2", "order3"):
        if feature.startswith(stem):
            return stem
    return feature.split("_")[0] if feature.startswith(("t32", "orbit")) else feature.replace("_rpm", "")


def plot_report(rep: dict, res: dict, out: Path) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    maps = {"before (nominal)": _map_entries(res.map_target, res.nominal_map),
            "after (selected effects)": _map_entries(res.map_target, res.final_map)}
    channels = sorted({e["channel"] for e in maps["before (nominal)"]})
    cols = sorted({("steady" if e["regime"].startswith("steady") else "runup") + " " + _group(e["feature"])
                   for e in maps["before (nominal)"]})
    fig, axes = plt.subplots(1, 2, figsize=(14, 0.32 * len(channels) + 2.5), sharey=True)
    vmax = max(1.0, max(e["gap"] for e in maps["before (nominal)"]))
    for ax, (title, entries) in zip(axes, maps.items()):
        grid = np.full((len(channels), len(cols)), np.nan)
        acc: dict = {}
        for e in entries:
            col = ("steady" if e["regime"].startswith("steady") else "runup") + " " + _group(e["feature"])
            acc.setdefault((channels.index(e["channel"]), cols.index(col)), []).append(e["gap"])
        for (i, j), g in acc.items():
            grid[i, j] = math.sqrt(np.mean(np.square(g)))
        im = ax.imshow(np.log10(np.maximum(grid, 1e-2)), aspect="auto", cmap="magma_r", vmin=-1, vmax=math.log10(vmax))
        ax.set_xticks(range(len(cols)), cols, rotation=60, ha="right", fontsize=7)
        ax.set_yticks(range(len(channels)), channels, fontsize=7)
        ax.set_title(f"gap map {title}, all runs")
    fig.colorbar(im, ax=axes, label="log10 RMS gap / noise floor")
    p = out / "gap_map.png"
    fig.savefig(p, dpi=110, bbox_inches="tight")
    plt.close(fig)
    paths.append(str(p))

    # order cuts: 1x amplitude per regime, rig vs nominal vs final
    show = [c for c in ("x", "y", "spring_right", "spring_left", "damper_right_1", "damper_left_1", "accel1_x",
                        "accel2_y") if c in channels][:8]
    fig, axes = plt.subplots(2, 4, figsize=(15, 6.5))
    for ax, ch in zip(axes.flat, show):
        for label, entries, style in (("rig", maps["before (nominal)"], "ko"),
                                      ("nominal", maps["before (nominal)"], "b^"),
                                      ("selected", maps["after (selected effects)"], "rx")):
            pts = sorted((_rpm(e["regime"]), e["rig"] if label == "rig" else e["sim"]) for e in entries
                         if e["channel"] == ch and e["feature"] == "order1_amp")
            if pts:
                ax.plot(*zip(*pts), style, label=label, ms=4, alpha=0.8)
        ax.set_title(f"{ch}: 1x amplitude", fontsize=9)
        ax.set_xlabel("drum speed (band centre) [rpm]", fontsize=8)
    if axes.flat[0].get_legend_handles_labels()[0]:
        axes.flat[0].legend(fontsize=7)
    for ax in list(axes.flat)[len(show):]:
        ax.axis("off")
    fig.tight_layout()
    p = out / "order_cuts.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(str(p))

    cands = rep["candidates"]
    fig, ax = plt.subplots(figsize=(8, 0.35 * len(cands) + 1.8))
    y = np.arange(len(cands))
    g = np.array([c["heldout_gap"] for c in cands])
    band = np.array([c["heldout_gap_band"] for c in cands])
    ax.barh(y, g, xerr=np.abs(band.T - g), color=["tab:green" if c["significant"] else "tab:gray" for c in cands])
    ax.axvline(rep["validation"]["nominal_gap"], color="b", ls="--", label="nominal")
    ax.axvline(rep["validation"]["recalibrated_gap"], color="k", ls=":", label="recalibrated only")
    ax.axvline(rep["validation"]["threshold"], color="r", lw=0.8, label="explained below")
    ax.set_yticks(y, [c["effect"] for c in cands])
    ax.set_xscale("log")
    ax.invert_yaxis()
    ax.set_xlabel("validation tolerance gap (bootstrap 16-84 %); green = significant")
    ax.legend(fontsize=7)
    fig.tight_layout()
    p = out / "candidates.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(str(p))
    return paths


def _rpm(regime: str) -> float:
    if regime.startswith("steady@"):
        return float(regime[7:-3])
    lo, hi = regime.split()[1][:-3].split("-")
    return 0.5 * (float(lo) + float(hi))


def write_report(out: Path, rep: dict, res, plots: bool = True) -> list[Path]:
    """report.json, report.md and the PNGs into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    pngs = plot_report(rep, res, out) if plots else []
    for name, text in (("report.json", json.dumps(_finite(rep), indent=1, default=_json_default, allow_nan=False)
                         + "\n"), ("report.md", report_md(rep, pngs))):
        # written aside and renamed: a reader never sees half a report
        (out / f"{name}.part").write_text(text)
        (out / f"{name}.part").replace(out / name)
    return [out / "report.json", out / "report.md", *map(Path, pngs)]


def _finite(o):
    """NaN/inf -> null: report.json stays standard JSON."""
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    if isinstance(o, (float, np.floating)) and not math.isfinite(o):
        return None
    return o


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
