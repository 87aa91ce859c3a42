"""Run every benchmark (quick or full) and print one table of their headline numbers.

Run ``python -m benchmarks.run_all [--quick] [--json OUT] [--only NAME ...]``.

Each benchmark runs as ``python -m benchmarks.<name> [--quick] --json <tmp>`` in its own
process (so each reports its own compile times, as a user would see them), one after
another; its JSON is collected into ``OUT`` (``{name: result}``, plus ``_table``) and the
headline entries (speed-ups, ms per generation, compile times, fractions, growth exponents)
are printed as one Markdown table, with the machine and versions above it (paste it into the
README).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BENCHMARKS = (
    "generation",
    "scaling",
    "roofline",
    "synthesis",
    "nugap",
    "nugap_zoom",
    "simulate",
    "engine",
    "mu",
    "refine",
)
HEADLINE = ("speedup", "ms_per_generation", "compile", "fraction", "exponent", "_s_per_")


def _flatten(d, prefix=""):
    """``{"a": {"b": 1}}`` → ``{"a.b": 1}`` (lists by index), numbers only."""
    out = {}
    items = d.items() if isinstance(d, dict) else enumerate(d) if isinstance(d, list) else ()
    for k, v in items:
        key = f"{prefix}{k}"
        if isinstance(v, dict | list):
            out.update(_flatten(v, key + "."))
        elif isinstance(v, int | float) and not isinstance(v, bool):
            out[key] = v
    return out


def headline(result: dict, limit: int = 5) -> dict:
    """Up to ``limit`` numeric entries, in the order of the words of ``HEADLINE`` (a repeated
    name, e.g. in every row of a size sweep, is taken from its last row: the largest size)."""
    flat = _flatten(result)
    last: dict = {}
    for k in flat:
        last[k.split(".")[-1]] = k  # later rows overwrite earlier ones
    picked: dict = {}
    for word in HEADLINE:
        for base, k in last.items():
            if word in base and k not in picked:
                picked[k] = flat[k]
    return dict(list(picked.items())[:limit])


def table(results: dict) -> str:
    """One Markdown table: benchmark, status, wall time, headline numbers."""
    lines = ["| benchmark | status | wall s | headline |", "|---|---|---|---|"]
    for name, r in results.items():
        if name.startswith("_"):
            continue
        status = r.get("_status", "ok")
        hl = ", ".join(f"{k} = {v:.4g}" for k, v in headline(r).items()) if status == "ok" else ""
        lines.append(f"| {name} | {status} | {r.get('_wall_s', float('nan')):.1f} | {hl} |")
    return "\n".join(lines)


def run(names, quick: bool) -> dict:
    results: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            out = Path(tmp) / f"{name}.json"
            cmd = [sys.executable, "-m", f"benchmarks.{name}", "--json", str(out)]
            if quick:
                cmd.insert(3, "--quick")
            if name == "scaling":
                cmd += ["--png", str(Path(tmp) / "scaling.png")]
            print(f"$ {' '.join(cmd[1:])}", flush=True)
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True)
            wall = time.perf_counter() - t0
            if proc.returncode == 0 and out.exists():
                r = json.loads(out.read_text())
                r["_status"] = "ok"
            else:
                r = {"_status": f"failed ({proc.returncode})", "_stderr": proc.stderr[-2000:]}
            r["_wall_s"] = wall
            results[name] = r
            print(proc.stdout.rstrip(), flush=True)
    return results


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="every benchmark in quick mode")
    ap.add_argument("--json", metavar="OUT", help="write all results as one JSON")
    ap.add_argument("--only", nargs="+", choices=BENCHMARKS, help="run only these")
    args = ap.parse_args(argv)
    results = run(args.only or BENCHMARKS, args.quick)
    first = next((r for r in results.values() if "machine" in r), None)
    if first is not None:
        m = first["machine"]
        print(f"\nmachine: {m['platform']}, {m['device']}; jax {m['jax']}, {m['date_utc']}")
    from jaxmode.pipeline._cache import cache_info

    c = cache_info()
    print(
        f"compilation cache: on ({c.path}); compile times are cold only where it was empty"
        if c.enabled
        else f"compilation cache: off ({c.reason}); compile times are cold"
    )
    from jaxmode.pipeline._xlaflags import fast_compile_reason

    on, why = fast_compile_reason()
    print(f"XLA CPU emitters: {'elemental (faster to compile)' if on else 'defaults'} ({why})")
    tab = table(results)
    print(tab)
    results["_table"] = tab
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)
    return results


if __name__ == "__main__":
    main()
