"""Run ``gravsym verify`` on every URDF of the example-robot-data wheel that Pinocchio loads.

    .venv/bin/python bench/erd_sweep.py [--samples N]

Floating-base robots are welded to the world (``fix_base=True``) and leaf links without an
inertial are massless (``allow_massless=True``), as Pinocchio takes them. Prints one line per robot:
degrees of freedom, base parameters, derivation seconds, verdict.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pinocchio as pin  # noqa: E402

import gravsym  # noqa: E402
from gravsym.io import example_robot_data_dir  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=200)
    args = ap.parse_args(argv)
    erd = example_robot_data_dir()
    failed = 0
    print(f"{'urdf':<58} {'dof':>4} {'base':>5} {'derive s':>9}  verdict")
    for f in sorted(erd.glob("*/*/*.urdf")):
        rel = str(f.relative_to(erd))
        try:
            pin.buildModelFromUrdf(str(f))
        except Exception:  # noqa: BLE001
            print(f"{rel:<58} {'':>4} {'':>5} {'':>9}  (Pinocchio cannot load it)")
            continue
        try:
            t = time.perf_counter()
            model = gravsym.derive(gravsym.load(f, fix_base=True, allow_massless=True))
            dt = time.perf_counter() - t
            rep = gravsym.verify(model, samples=args.samples)
            verdict = "PASS" if rep.passed else "FAIL"
            failed += not rep.passed
            print(f"{rel:<58} {model.dof:>4} {model.base.count:>5} {dt:>9.2f}  {verdict}", flush=True)
        except gravsym.GravsymError as exc:
            print(f"{rel:<58} {'':>4} {'':>5} {'':>9}  refused: {exc.what}", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
