"""``python -m swarmrt.evaluation.paired_merge A.json B.json ... --json OUT``: several ``swarmrt eval control``
outputs (``--json`` files or ``--partial`` JSON-lines files of runs cut short) merged into one payload with the
issue-14 targets judged (:func:`swarmrt.evaluation.paired.targets`). Apart from :mod:`.paired` because it reads
:mod:`.control`'s rows, and :mod:`.common` (which :mod:`.control` imports) uses :mod:`.paired`."""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

from swarmrt.evaluation.paired import targets


def complete_seeds(trials: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The trials of the seeds that every method of their (scenario, regime) cell flew (a run cut short)."""
    cells: dict[tuple, dict[str, set]] = {}
    for t in trials:
        cells.setdefault((t["scenario"], t.get("regime")), {}).setdefault(t["method"], set()).add(t["seed"])
    keep = {c: set.intersection(*by.values()) for c, by in cells.items()}
    return [t for t in trials if t["seed"] in keep[(t["scenario"], t.get("regime"))]]


def merge(files: Sequence[str], commands: Sequence[str]) -> dict[str, Any]:
    """One payload of several ``eval control --json`` files (their rows and trials) or ``--partial`` JSON-lines
    files (the rows of their complete seeds, :func:`complete_seeds`), with :func:`targets`."""
    from swarmrt.evaluation.control import table_rows

    rows, trials, protocol = [], [], None
    for f in files:
        text = open(f).read()
        if f.endswith(".jsonl"):
            part = complete_seeds([json.loads(line) for line in text.splitlines() if line.strip()])
            rows += table_rows(part)
            trials += part
        else:
            payload = json.loads(text)
            rows += payload["rows"]
            trials += payload["trials"]
            protocol = protocol or payload.get("protocol")
    return {"commands": list(commands), "files": list(files), "rows": rows, "trials": trials,
            "targets": targets(rows), "protocol": protocol}  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m swarmrt.evaluation.paired_merge A.json B.json ... --json OUT [--command CMD ...]``."""
    import argparse

    from swarmrt.fileio import atomic_write_json

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("files", nargs="+")
    ap.add_argument("--json", required=True)
    ap.add_argument("--command", action="append", default=[], help="the command that wrote each file")
    args = ap.parse_args(argv)
    payload = merge(args.files, args.command)
    atomic_write_json(args.json, payload)
    for scen, items in payload["targets"].items():
        for t in items:
            red = "-" if t["reduction"] is None else f"{100 * t['reduction']:+.1f} %"
            extra = f" tracking {100 * t['tracking_worse']:+.1f} %" if "tracking_worse" in t else ""
            print(f"{scen:<15} {t['method']:<8} vs {t['vs']:<8} reduction {red} (goal {100 * t['goal']:.0f} %) "
                  f"wins {t['wins']}/{t['trials']} ci95 [{t['ci95'][0]:.4g}, {t['ci95'][1]:.4g}]{extra} "
                  f"{ {True: 'MET', False: 'missed', None: 'n/a'}[t.get('met_all', t['met'])]}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
