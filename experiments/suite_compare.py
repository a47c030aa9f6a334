"""Two caches of the scenario suite, row by row: RMAPPO of one against RMAPPO of the other on the same episodes.

    python experiments/suite_compare.py results/suite <worktree>/results/suite [--scenarios paper eta_0.2]

Each cache is a ``results/suite`` folder as ``reproduce.py --suite`` writes it (``scenarios/<name>.json``): for
instance today's, and one a worktree wrote with a candidate default. For every scenario both hold with RMAPPO
evaluated on the same episodes, it prints the candidate's RMAPPO (mean of its seeds per episode) paired against
the base's, and each against `optimization` (the candidate's cache), the candidate against the orbit reference
flown at v* (`optimization_orbit_const`), with 95 % CIs over the episodes, and the
candidate's α polished at decision time where it was evaluated. Reads the two caches only; evaluates nothing.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.reproduce.suite import SCENARIOS, paired_percent  # noqa: E402


def _row(path: Path) -> dict | None:
    if not path.exists():
        return None
    row = json.loads(path.read_text())
    return row if row.get("rmappo") else None


def compare(base: Path, candidate: Path, scenarios: list[str]) -> list[dict]:
    """One dict per scenario that both caches hold with RMAPPO, on the same episodes (others skipped, named)."""
    out = []
    for name in scenarios:
        old, new = (_row(root / "scenarios" / f"{name}.json") for root in (base, candidate))
        if old is None or new is None:
            continue
        if (old["seed"], old["episodes"]) != (new["seed"], new["episodes"]):
            print(f"{name}: the caches hold other episodes; skipped")
            continue
        opt = np.asarray(new["methods"]["optimization"]["cost"])
        a, b = np.asarray(new["rmappo"]["cost"]), np.asarray(old["rmappo"]["cost"])
        row = {"scenario": name, "seeds": (len(new["runs"]), len(old["runs"])), "cost": (a.mean(), b.mean()),
               "candidate_vs_base": paired_percent(a, b), "candidate_vs_opt": paired_percent(a, opt),
               "base_vs_opt": paired_percent(b, opt),
               "candidate_vs_orbit_const": paired_percent(a, np.asarray(new["methods"]["optimization_orbit_const"]["cost"]))}
        if new.get("rmappo_polish"):
            row["polish_vs_opt"] = paired_percent(np.asarray(new["rmappo_polish"]["cost"]), opt)
        out.append(row)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("base", type=Path, help="a results/suite folder (e.g. today's)")
    parser.add_argument("candidate", type=Path, help="another results/suite folder (e.g. a worktree's)")
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    args = parser.parse_args(argv)
    pct = "{:+.2f} % ± {:.2f}".format
    print("| scenario | seeds (candidate, base) | cost (candidate, base) | candidate vs base | candidate vs `optimization`"
          " | base vs `optimization` | candidate vs the orbit reference at v* | candidate with α polished vs `optimization` |")
    print("|---|---|---|---|---|---|---|---|")
    for r in compare(args.base, args.candidate, args.scenarios):
        polish = pct(*r["polish_vs_opt"]) if "polish_vs_opt" in r else "—"
        print(f"| {r['scenario']} | {r['seeds'][0]}, {r['seeds'][1]} | {r['cost'][0]:.3f}, {r['cost'][1]:.3f} | "
              f"{pct(*r['candidate_vs_base'])} | {pct(*r['candidate_vs_opt'])} | {pct(*r['base_vs_opt'])} | "
              f"{pct(*r['candidate_vs_orbit_const'])} | {polish} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
