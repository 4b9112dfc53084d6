"""Runs a campaign on Dask: an existing cluster (``scheduler``) or a local one.

    OUT/runs.jsonl     one JSON record per finished run, appended and fsync'ed as each run
                       completes (a crash or Ctrl-C loses only the runs in flight)
    OUT/runs/run_NNNN  each run's results folder (``keep_runs``; on a remote worker, that
                       path on the worker's machine)
    OUT/campaign.md, campaign.json, runs.csv, margins.png   the summary, written (atomically)
                       only once every run has a record

Without ``scheduler`` a ``LocalCluster`` is started with one single-threaded worker process
per core (the runs are Python-bound: threads would share one GIL). Workers rebuild each run
from its overrides (``campaign.worker.run_one``). ``resume=True`` reads runs.jsonl and
submits only the runs whose key (``campaign.spec.run_key``: a hash of the overrides) has no
record yet.

Everything that can be refused is refused before OUT is created: the spec and its draws,
the scheduler's address (``tcp://HOST:PORT``) and a first TCP connection to it, the number
of workers, OUT itself (``results.folder.check_claim``). Then OUT is created and marked, and
the cluster started (the scheduler must answer within ``connect_timeout`` seconds); if that
fails, the folder just created goes again, so a campaign that cannot start leaves nothing
behind.
"""

import dataclasses
import json
import logging
import os
import sys
import time
from pathlib import Path

from drake_exo.campaign.report import STATUSES, markdown, plot_margins, summarize_runs, write_csv
from drake_exo.campaign.scheduler import (
    DEFAULT_CONNECT_TIMEOUT,
    check_connect_timeout,
    check_scheduler_address,
    check_workers,
    probe_scheduler,
    unreachable,
)
from drake_exo.campaign.spec import CampaignSpec, make_tasks
from drake_exo.campaign.worker import run_one
from drake_exo.config_io import ConfigError, check_input_file
from drake_exo.results.folder import MARKER, check_claim, claim_output_folder, read_marker

__all__ = ["RECORDS", "CampaignProgress", "RecordStream", "load_records", "run_campaign",
           "run_tasks"]

#: The streamed records' file name inside OUT.
RECORDS = "runs.jsonl"
def _check_record(record, path: Path, line: int) -> dict:
    """A record as ``run_one`` writes it, or ConfigError naming the file and line."""
    def bad(reason: str) -> ConfigError:
        return ConfigError(str(path), f"line {line}", f"not a run record: {reason}")

    if not isinstance(record, dict):
        raise bad("expected a JSON object")
    for name, kinds in (("key", str), ("index", int), ("status", str), ("claims", dict),
                        ("overrides", list), ("message", str), ("wall_time_s", (int, float))):
        if not isinstance(record.get(name), kinds) or isinstance(record.get(name), bool):
            raise bad(f"'{name}' missing or of the wrong type")
    if record["status"] not in STATUSES:
        raise bad(f"unknown status {record['status']!r}")
    for cid, claim in record["claims"].items():
        if not (isinstance(claim, dict) and isinstance(claim.get("status"), str)
                and "margin" in claim):
            raise bad(f"claim {cid!r} has no status and margin")
    return record


def load_records(path: Path) -> dict[str, dict]:
    """Records of runs.jsonl by key (a later record of a key wins). A last line cut short by
    a crash is ignored; any other unreadable line is an error naming the file and line."""
    records: dict[str, dict] = {}
    if not os.path.lexists(path):
        return records
    check_input_file(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(str(path), "<file>", f"cannot read the records: {e}") from None
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as e:
            if i == len(lines) - 1:
                break  # the write in flight when the campaign stopped
            raise ConfigError(str(path), f"line {i + 1}", f"not a JSON record: {e}") from None
        record = _check_record(record, path, i + 1)
        records[record["key"]] = record
    return records


class RecordStream:
    """Appends one JSON line per record and fsyncs it: a record on disk is a finished run."""

    def __init__(self, path: Path):
        # A line cut short by a crash (load_records skipped it) is dropped before appending,
        # so the next record starts on a line of its own.
        if path.exists():
            data = path.read_bytes()
            if data and not data.endswith(b"\n"):
                with open(path, "r+b") as f:
                    f.truncate(data.rfind(b"\n") + 1)
        self._file = open(path, "a")

    def append(self, record: dict) -> None:
        self._file.write(json.dumps(record, default=float) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()


class CampaignProgress:
    """Runs done, failures so far and the estimated time left, on stderr: a bar redrawn in
    place on a terminal, else one line per finished run."""

    def __init__(self, total: int, done: int, failed: int, enabled: bool = True,
                 stream=sys.stderr):
        self.total, self.done, self.failed = total, done, failed
        self.resumed = done
        self.enabled, self.stream = enabled, stream
        self.tty = stream.isatty()
        self.start = time.perf_counter()

    def text(self) -> str:
        elapsed = time.perf_counter() - self.start
        new = self.done - self.resumed
        left = self.total - self.done
        eta = "—" if new == 0 else _clock(elapsed / new * left)
        bar = "#" * int(30 * self.done / max(self.total, 1))
        return (f"[{bar:<30}] {self.done}/{self.total} runs, {self.failed} failed, "
                f"{_clock(elapsed)} elapsed, ETA {eta}")

    def update(self, record: dict) -> None:
        self.done += 1
        self.failed += record["status"] != "ok"
        if not self.enabled:
            return
        if self.tty:
            print(f"\r{self.text()}", end="", file=self.stream, flush=True)
        else:
            print(f"{self.text()}  (run {record['index']}: {record['status']}, "
                  f"{record['wall_time_s']:.1f} s)", file=self.stream, flush=True)

    def close(self) -> None:
        if self.enabled and self.tty:
            print(file=self.stream)


def _clock(seconds: float) -> str:
    m, s = divmod(round(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def _client(scheduler: str | None, workers: int | None, connect_timeout: float):
    """A Dask client of the scheduler at ``scheduler`` (ConfigError naming --scheduler if it
    does not answer within ``connect_timeout`` s), or of a new local cluster."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout=f"{connect_timeout}s"), None
        except (OSError, TimeoutError) as e:  # it went away, or it does not answer as one
            reason = (str(e).splitlines() or [type(e).__name__])[0]
            raise unreachable(scheduler, connect_timeout, reason) from None
        except Exception as e:  # what answered there speaks another protocol
            raise unreachable(scheduler, connect_timeout, f"what answered is not a Dask "
                              f"scheduler: {type(e).__name__}") from None
    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                           processes=True, dashboard_address=None,
                           silence_logs=logging.ERROR)
    return Client(cluster), cluster


def _unclaim(folder: Path) -> None:
    """Removes a campaign folder that ``claim_output_folder`` has just created or emptied,
    if it still holds nothing but the marker (the folder itself stays if it was there)."""
    if {p.name for p in folder.iterdir()} <= {MARKER}:
        (folder / MARKER).unlink(missing_ok=True)
        try:
            folder.rmdir()
        except OSError:
            pass


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(text)
    os.replace(tmp, path)


def run_campaign(spec: CampaignSpec, out: Path, *, scheduler: str | None = None,
                 workers: int | None = None, resume: bool = False, keep_runs: bool = True,
                 figures: bool = True, progress: bool = True, overwrite: bool = False,
                 connect_timeout: float = DEFAULT_CONNECT_TIMEOUT) -> dict:
    """Runs the campaign into OUT (module docstring) and returns the summary.

    ``scheduler``: a Dask scheduler address (``tcp://host:8786``), which must answer within
    ``connect_timeout`` s; None starts a local cluster of ``workers`` processes (default: one
    per core). Raises ConfigError, before OUT is created, for a bad spec, address, worker
    count or OUT, or an unreachable scheduler; and if OUT already holds records and
    ``resume`` is false. KeyboardInterrupt propagates after the finished runs are on disk
    (the summary is then not written).
    """
    wall_start = time.perf_counter()
    spec.validate()
    if scheduler is not None:
        scheduler = check_scheduler_address(scheduler)
    check_workers(workers)
    check_connect_timeout(connect_timeout)
    if scheduler is not None:
        probe_scheduler(scheduler, connect_timeout)
    # Refuses '', '.', files, foreign folders and other kinds; an earlier campaign needs
    # resume or overwrite. Nothing is created yet.
    target = check_claim(out, "campaign", overwrite=overwrite, resume=resume)
    tasks = make_tasks(spec, target / "runs" if keep_runs else None)  # validates the draws
    done, n_workers = run_tasks(tasks, target, "campaign", scheduler=scheduler,
                                workers=workers, resume=resume, overwrite=overwrite,
                                progress=progress, connect_timeout=connect_timeout)
    out = target
    records = sorted(done.values(), key=lambda r: r["index"])
    summary = summarize_runs(records)
    summary["spec"] = dataclasses.asdict(spec)
    summary["executor"] = dict(scheduler=scheduler or "LocalCluster",
                               workers=n_workers,
                               wall_time_s=time.perf_counter() - wall_start)
    title = (f"Monte-Carlo campaign: {Path(spec.scenario).stem}, {summary['runs']} runs of "
             f"{spec.duration} s, seed {spec.seed}")
    if figures:
        plot_margins(summary, out / "margins.png")
    write_csv(records, out / ".runs.csv.partial")
    os.replace(out / ".runs.csv.partial", out / "runs.csv")
    _write_atomic(out / "campaign.json", json.dumps(dict(summary=summary, runs=records),
                                                    indent=1, default=float))
    _write_atomic(out / "campaign.md", markdown(summary, title, records))
    return summary


def run_tasks(tasks: list[dict], target: Path, kind: str, *, scheduler: str | None = None,
              workers: int | None = None, resume: bool = False, overwrite: bool = False,
              progress: bool = True,
              connect_timeout: float = DEFAULT_CONNECT_TIMEOUT) -> tuple[dict, int]:
    """Runs ``tasks`` (``worker.run_one``'s) into the folder ``target`` of ``kind``, already
    checked by ``check_claim`` (as are ``scheduler``, ``workers`` and ``connect_timeout``):
    reads OUT/runs.jsonl with ``resume``, claims the folder, starts the cluster (a folder
    just claimed goes again if it cannot start), submits the runs without a record and
    streams each record. Returns (the records of ``tasks`` by key, the number of workers;
    0 if nothing was left to run). Shared by ``run_campaign`` and analysis scripts that
    build their own task lists (``analysis/digital_controller.py``)."""
    records_path = target / RECORDS
    done = load_records(records_path) if resume else {}
    keys = {t["key"] for t in tasks}
    stale = set(done) - keys
    if stale:
        print(f"note: {len(stale)} records in {records_path} are not runs of this campaign "
              "(other seed or ranges) and are left out of its summary", file=sys.stderr)
    done = {k: r for k, r in done.items() if k in keys}
    todo = [t for t in tasks if t["key"] not in done]
    fresh = not (resume and read_marker(target) is not None)
    out = claim_output_folder(target, kind, overwrite=overwrite, resume=resume)
    client = cluster = None
    try:
        try:
            if todo:
                client, cluster = _client(scheduler, workers, connect_timeout)
        except BaseException:  # no cluster: the folder just claimed goes again
            if fresh:
                _unclaim(out)
            raise
        if progress or resume:
            print(f"{kind}: {len(tasks)} runs, {len(done)} already done, submitting "
                  f"{len(todo)}", file=sys.stderr, flush=True)
        bar = CampaignProgress(len(tasks), len(done),
                               sum(r["status"] != "ok" for r in done.values()), progress)
        n_workers = _execute(todo, records_path, done, bar, client) if todo else 0
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    return done, n_workers


def _execute(todo: list[dict], records_path: Path, done: dict, bar: CampaignProgress,
             client) -> int:
    """Submits ``todo`` to ``client`` and streams each finished record to disk and into
    ``done``; returns the number of workers the cluster had at the start."""
    from dask.distributed import as_completed

    stream = RecordStream(records_path)
    futures = []
    try:
        n_workers = len(client.nthreads())
        bar.start = time.perf_counter()  # the ETA counts run time, not the cluster's start
        futures = [client.submit(run_one, t, key=f"drake_exo-run-{t['key']}", pure=False)
                   for t in todo]
        by_key = {f.key: t for f, t in zip(futures, todo, strict=True)}
        for future in as_completed(futures):
            try:
                record = future.result()
            except Exception as e:  # the worker died (run_one itself never raises)
                t = by_key[future.key]
                record = dict(index=t["index"], key=t["key"], overrides=t["overrides"],
                              status="error", claims={}, wall_time_s=0.0,
                              message=f"worker failed: {type(e).__name__}: {e}")
            stream.append(record)
            done[record["key"]] = record
            bar.update(record)
        n_workers = max(n_workers, len(client.nthreads()))
    finally:
        bar.close()
        stream.close()
        for f in futures:
            f.cancel()
    return n_workers
