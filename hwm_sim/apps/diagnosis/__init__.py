"""Sim-to-real gap diagnosis (issues 4, 8): where the gap lies, which unmodelled effect causes it,
how far it shrinks on test runs no choice used, and whether that explains the gap within
noise plus a declared model-form tolerance.  See docs/diagnosis.md.

:func:`diagnose` is ``hwm diagnose``; the gap benchmark calls the same function on data sets
it wrote to disk, so the diagnosis only ever sees contract bags.
"""
from __future__ import annotations

from pathlib import Path

from hwm_sim.apps.errors import AppError


class SchedulerError(AppError):
    """``--scheduler`` was given but Dask's distributed client is unavailable or unreachable."""


def dask_client(address: str):
    """A Dask distributed client of the scheduler at ``address`` (candidate fits are the tasks)."""
    try:
        from distributed import Client
    except ImportError:
        raise SchedulerError("--scheduler needs Dask's distributed package (pip install 'hwm_sim[dask]'); "
                             "without it the fits run on local threads (--jobs)") from None
    try:
        return Client(address)
    except OSError as exc:
        raise SchedulerError(f"--scheduler {address}: cannot reach the Dask scheduler ({exc})") from None


def load_dataset(folder: Path, cfg):
    """A data set folder (bags or a summary CSV) loaded for the diagnosis."""
    from hwm_sim.apps.diagnosis.dataset import DiagnosisInputError, load_bags
    from hwm_sim.apps.diagnosis.summary import is_summary_dataset, load_summary

    if not folder.is_dir():
        raise DiagnosisInputError(f"{folder}: not a folder (a data set is a folder of bags or a summary CSV)")
    return load_summary(folder, cfg) if is_summary_dataset(folder) else load_bags(folder, cfg)


def diagnose(dataset, out, config=None, jobs: int | None = None, effects=None, heldout=None,
             scheduler: str | None = None, plots: bool = True, log=print, shown_dataset: str | None = None) -> dict:
    """Diagnose the data set folder ``dataset`` into ``out`` (report.json, report.md, PNGs).

    ``shown_dataset`` is the data set as the report names it, for one read from a staging folder
    that is renamed afterwards (default: ``dataset``)."""
    from threadpoolctl import threadpool_limits

    from hwm_sim.apps.diagnosis.attribution import Diagnosis
    from hwm_sim.apps.diagnosis.calibrated import write_calibrated
    from hwm_sim.apps.diagnosis.effects import load_effects
    from hwm_sim.apps.diagnosis.report import build_report, write_report
    from hwm_sim.core.config import load_config

    cfg = load_config(config)
    folder = Path(dataset)
    loaded = load_dataset(folder, cfg)
    for problem in loaded.dropped:
        log(f"input: {problem}")
    for note in loaded.notes:
        log(f"note: {note}")
    library = load_effects()
    client = dask_client(scheduler) if scheduler else None
    try:
        mapper = (lambda fn, jobs_: client.gather(client.map(fn, list(jobs_), pure=False))) if client else None
        # the diagnosis runs its simulations and fits in parallel (threads, benchmark processes):
        # BLAS threads on top of them oversubscribe the cores (a tall SVD ran 5-70 times slower)
        with threadpool_limits(1, user_api="blas"):
            res = Diagnosis(loaded, cfg, library, effects, heldout, workers=jobs, mapper=mapper, log=log).run()
    finally:
        if client is not None:
            client.close()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "calibrated.yaml"
    shown = shown_dataset or str(folder)
    missing = write_calibrated(path, cfg, res.final_fit.parts, shown)
    rep = build_report(res, loaded, library, shown, cfg.source,
                       {"path": path.name, "not_expressed": missing})
    write_report(out, rep, res, plots)
    return rep
