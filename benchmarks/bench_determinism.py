"""The same results on any machine: every built-in's digests under each math kernel the CPU runs.

OpenBLAS picks a kernel for the CPU at run time, or the one ``OPENBLAS_CORETYPE``
names (this workplace sets it on some processors, as older OpenBLAS builds
misbehave on them). numpy picks SIMD loops by CPU feature
(``NPY_DISABLE_CPU_FEATURES`` turns some off) and numba compiles for the host
CPU (``NUMBA_CPU_NAME=generic``: for none in particular). Each variant here is
one child process with that one variable set, computing the digests of every
built-in as ``tests/scenarios/test_builtin_digests.py`` does; the table says
which kernel actually ran (threadpoolctl) and whether the digests equal the
stored ones. The tests never set these variables: this is the by-hand check.

    python benchmarks/bench_determinism.py [--coretypes Haswell,Zen,...]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CORETYPES = ("Haswell", "Zen", "SkylakeX", "Cooperlake", "Sandybridge", "Nehalem", "Prescott")
NPY_AVX512 = "AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR"
CHILD = """
import json, sys
sys.path.insert(0, {root!r})
import threadpoolctl
from tests.scenarios.test_builtin_digests import STORE, digests
kernel = sorted({{i.get("architecture") for i in threadpoolctl.threadpool_info()
                 if i.get("internal_api") == "openblas"}})
out = {{n: digests(n, STORE["ticks"]) for n in sorted(STORE["digests"])}}
print(json.dumps({{"kernel": kernel, "digests": out}}))
"""


def run(env_extra: dict[str, str | None]) -> tuple[dict, float]:
    env = dict(os.environ)
    for k, v in env_extra.items():
        if v is None:
            env.pop(k, None)
        else:
            env[k] = v
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", CHILD.format(root=str(ROOT))], env=env,
                          capture_output=True, text=True, check=False)
    if done.returncode != 0:
        return {"error": done.stderr.strip().splitlines()[-1:]}, time.perf_counter() - t0
    return json.loads(done.stdout.strip().splitlines()[-1]), time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--coretypes", default=",".join(CORETYPES))
    args = ap.parse_args(argv)
    stored = json.loads((ROOT / "tests" / "data" / "builtin_digests.json").read_text())["digests"]
    variants: list[tuple[str, dict[str, str | None]]] = [
        ("OPENBLAS_CORETYPE unset", {"OPENBLAS_CORETYPE": None, "OPENBLAS_L2_SIZE": None})]
    variants += [(f"OPENBLAS_CORETYPE={c}", {"OPENBLAS_CORETYPE": c})
                 for c in args.coretypes.split(",") if c]
    variants += [("NPY_DISABLE_CPU_FEATURES=<AVX-512>", {"NPY_DISABLE_CPU_FEATURES": NPY_AVX512}),
                 ("NPY_DISABLE_CPU_FEATURES=<AVX-512, AVX2, FMA3, AVX>",
                  {"NPY_DISABLE_CPU_FEATURES": NPY_AVX512 + " AVX2 FMA3 F16C AVX"}),
                 ("NUMBA_CPU_NAME=generic", {"NUMBA_CPU_NAME": "generic"})]
    print(f"{'variant':52s} {'OpenBLAS kernel':16s} {'digests':>10s} {'s':>5s}")
    failures = 0
    for label, extra in variants:
        result, seconds = run(extra)
        if "error" in result:
            print(f"{label:52s} {'-':16s} {'error':>10s} {seconds:5.0f}  {result['error']}")
            continue
        differing = sorted(f"{n}:{k}" for n, d in result["digests"].items()
                           for k, v in d.items() if stored.get(n, {}).get(k) != v)
        failures += bool(differing)
        verdict = "stored" if not differing else f"{len(differing)} differ"
        print(f"{label:52s} {','.join(result['kernel']):16s} {verdict:>10s} {seconds:5.0f}"
              + ("" if not differing else "  " + " ".join(differing)))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
