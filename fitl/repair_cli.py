"""``fitl run SCENARIO --repair [--rounds N]``: the repair loop (:mod:`fitl.repair_loop`) at a
terminal: a line per round on stdout, each sweep's progress bar on stderr, the verdict and a
reason per remaining failure at the end. Exit 0: every case clean; 1: not repaired (the best
round's route kept); 2: bad input."""

from __future__ import annotations

import argparse

from . import commands
from .commands import _aircraft_dir, _inputs, _load
from .errors import UsageError
from .exits import EXIT_FINDING, EXIT_OK
from .outputs import refuse_inputs, run_dir
from .terminal import Progress, say

OUTPUTS = ("route.geojson", "rounds.csv", "report.html", "sweep", "rounds")


def cmd_run(args: argparse.Namespace) -> int:
    """``fitl run``: with ``--repair`` the loop, else one flight (:func:`fitl.commands.cmd_run`)."""
    if args.repair:
        return cmd_repair(args)
    for flag in ("rounds", "workers", "address"):
        if getattr(args, flag) is not None:
            raise UsageError(f"--{flag}: only with --repair")
    if args.engine != "local":
        raise UsageError("--engine: only with --repair")
    return commands.cmd_run(args)


def cmd_repair(args: argparse.Namespace) -> int:
    # the sweep's stack loads only when a repair runs: a plain `fitl run` stays as quick
    from .campaign_cli import _Bar, engine_of
    from .repair_loop import DEFAULT_ROUNDS, rounds_text, run_repair

    for flag in ("live", "realtime"):
        if getattr(args, flag, None) is not None:
            raise UsageError(f"--{flag}: one flight's; --repair flies a sweep's cases at once")
    for flag in ("wind", "aircraft", "turbulence", "seed"):
        if getattr(args, flag) is not None:
            raise UsageError(
                f"--{flag}: --repair flies the conditions of the scenario's [validation] table;"
                " set them there"
            )
    for flag in ("live", "realtime"):  # a repair flies many cases at once: none to watch
        if getattr(args, flag) is not None:
            raise UsageError(f"--{flag}: not with --repair")
    engine = engine_of(args)
    scenario, path = _load(args.scenario, args, plans=True)
    if args.output is not None:
        refuse_inputs([args.output / name for name in OUTPUTS], _inputs(path))
    rounds = args.rounds or DEFAULT_ROUNDS
    with run_dir(args.output, f"{scenario.name}-repair") as out_dir:
        bar = _Bar()

        def tell(line: str) -> None:
            bar.close()
            bar.bar = Progress("sweep")  # the next sweep's bar on a line of its own
            say(line)

        try:
            result = run_repair(
                scenario,
                out_dir,
                rounds=rounds,
                engine=engine,
                workers=args.workers,
                address=args.address,
                aircraft_dir=_aircraft_dir(scenario, path),
                say=tell,
                progress=bar,
            )
        except KeyboardInterrupt:
            bar.close()
            raise KeyboardInterrupt(
                f"the best round so far is kept in {out_dir}/ (route.geojson, rounds.csv,"
                " report.html)"
            ) from None
        bar.close()
    if result.ok:
        say(f"OK: every case clean in round {result.best_index} of {len(result.rounds)}")
    else:
        best = f"round {result.best_index}'s route kept" if result.rounds else "no route"
        say(f"FAIL: not repaired in {len(result.rounds)} of {rounds_text(rounds)} ({best})")
        for reason in result.reasons:
            say(f"  {reason}")
    made = [n + "/" * (out_dir / n).is_dir() for n in OUTPUTS if (out_dir / n).exists()]
    say(f"outputs: {out_dir}/ ({', '.join(made)})")
    return EXIT_OK if result.ok else EXIT_FINDING
