"""``kneetrack worker``: run processing jobs from the broker (a club's deployment, docs/workers.md).
Any number of them, on any machine that reaches the database, the broker and the data folder."""

from __future__ import annotations

import argparse
import signal
import threading

from kneetrack.errors import InputError


def register(subparsers: argparse._SubParsersAction) -> None:
    from kneetrack.cli.serve import add_storage_options

    p = subparsers.add_parser("worker", help="process uploads queued by `kneetrack serve` (needs a broker)",
                              description="Run processing jobs (uploads, reprocessing, method comparisons) "
                                          "that kneetrack servers queue on the broker. Start any number, on "
                                          "any machine that reaches the database, the broker and the data "
                                          "folder. Settings also come from KNEETRACK_* environment variables.")
    add_storage_options(p)
    p.add_argument("--broker-url", default=None,
                   help="the broker, e.g. redis://127.0.0.1:6379/0 (default $KNEETRACK_BROKER_URL)")
    p.add_argument("--threads", type=int, default=1,
                   help="jobs run at once in this process (default %(default)s; one per core is plenty)")
    p.set_defaults(func=run)


def _settings(args: argparse.Namespace):
    from kneetrack.cli.serve import _settings as storage_settings

    settings = storage_settings(args)
    if args.broker_url:
        settings = settings.model_copy(update={"broker_url": args.broker_url})
    if not settings.broker_url:
        raise InputError("no broker to take jobs from: give --broker-url redis://HOST:6379/0 or set "
                         "KNEETRACK_BROKER_URL (the same as the servers'). Without a broker, `kneetrack serve` "
                         "processes uploads itself and no worker is needed.")
    if args.threads < 1:
        raise InputError(f"--threads must be 1 or more, not {args.threads}.")
    return settings


def _where(url: str) -> str:
    """A URL without its password, for printing."""
    from sqlalchemy.engine import make_url

    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:
        return url.split("@")[-1]


def run(args: argparse.Namespace) -> int:
    from kneetrack.service import job_queue
    from kneetrack.service.db import make_engine, make_sessionmaker, run_migrations
    from kneetrack.service.job_work import JobWork
    from kneetrack.service.storage import FileStore

    settings = _settings(args)
    engine = make_engine(settings)
    if settings.run_migrations:
        run_migrations(engine)
    factory = make_sessionmaker(engine)
    runner = job_queue.DramatiqJobRunner(settings, factory)
    work = JobWork(factory, FileStore(settings.data_dir), runner.submit, threading.Event(),
                   settings.job_max_attempts)
    worker = job_queue.QueueWorker(runner.actors, work, args.threads, job_queue.poll_ms(settings))
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    try:
        worker.start()
        # what was left queued or processing (a Redis restart lost its messages, or no worker ran): again
        resumed = runner.resume_unfinished() if settings.resume_jobs else []
        print(f"kneetrack worker: {args.threads} thread(s) processing jobs from {_where(settings.broker_url)} "
              f"(namespace {settings.broker_namespace}) for {_where(settings.database_url)}, files in "
              f"{settings.data_dir}; {len(resumed)} unfinished recording(s) queued again; Ctrl+C to stop",
              flush=True)
        while not stop.wait(1.0):
            pass
        print("kneetrack worker: stopping (running jobs are queued again for another worker)", flush=True)
        worker.stop()
    finally:
        runner.shutdown()
        engine.dispose()
    return 0
