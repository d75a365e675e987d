"""theta against box size L for free and walled boxes: weighted least squares of
theta_L = theta_inf + c / L (and, as a check of the 1/L form, + e / L^2), each point weighted by
1 / SE^2, from the results.json of the run folders named disk-BOUNDARY-L in RUNS_DIR (e.g. disk-free-100),
or from series.csv (the summary of those folders kept here). Prints a table and the fits; the
periodic value of disks is 0.5470735 (RSA literature).

    python3 fit.py RUNS_DIR | series.csv
"""

import json
import re
import sys
from pathlib import Path

import numpy as np

PERIODIC = 0.5470735


def series(runs: Path):
    if runs.suffix == ".csv":
        import csv

        with open(runs) as f:
            return [
                (r["boundary"], int(r["L"]), int(r["packings"]), float(r["theta_mean"]),
                 float(r["theta_se"]))
                for r in csv.DictReader(f)
            ]
    rows = []
    for folder in sorted(runs.iterdir()):
        m = re.fullmatch(r"disk-(free|wall|periodic)-(\d+)", folder.name)
        if not m or not (folder / "results.json").exists():
            continue
        s = json.loads((folder / "results.json").read_text())["series"]
        theta = s.get("theta")
        if not theta or not theta.get("se") or s.get("unfinished"):
            continue  # a series still running
        rows.append((m.group(1), int(m.group(2)), s["saturated"], theta["mean"], theta["se"]))
    return rows


def fit(L, theta, se, powers):
    """Weighted least squares of theta = sum_k a_k L^-p_k; returns coefficients, their standard
    errors, chi2 and degrees of freedom."""
    L, theta, se = (np.asarray(v, dtype=np.float64) for v in (L, theta, se))
    A = np.stack([L ** -p for p in powers], axis=1) / se[:, None]
    b = theta / se
    coef, *_ = np.linalg.lstsq(A, b, rcond=None)
    cov = np.linalg.inv(A.T @ A)
    chi2 = float(np.sum((A @ coef - b) ** 2))
    return coef, np.sqrt(np.diag(cov)), chi2, len(L) - len(powers)


def main():
    rows = series(Path(sys.argv[1]))
    print("boundary      L  packings  theta          SE")
    for b, L, n, mean, se in sorted(rows, key=lambda r: (r[0], r[1])):
        print(f"{b:9s} {L:5d}  {n:8d}  {mean:.7f}  {se:.2e}")
    print()
    for b in ("free", "wall", "periodic"):
        pts = sorted((L, m, s) for bb, L, n, m, s in rows if bb == b)
        if len(pts) < 3:
            continue
        L, theta, se = zip(*pts)
        for powers, name in (((0, 1), "theta_inf + c/L"), ((0, 1, 2), "theta_inf + c/L + e/L^2")):
            if len(L) <= len(powers):
                continue
            coef, err, chi2, dof = fit(L, theta, se, powers)
            terms = ", ".join(
                f"{k} = {c:+.6f} +- {e:.6f}" for k, c, e in zip(("theta_inf", "c", "e"), coef, err)
            )
            pull = (coef[0] - PERIODIC) / err[0]
            print(f"{b:9s} {name:24s} {terms}; chi2 = {chi2:.2f} on {dof} dof; "
                  f"(theta_inf - {PERIODIC}) / SE = {pull:+.2f}")
        # the two largest boxes alone
        if len(L) >= 3:
            coef, err, chi2, dof = fit(L[-3:], theta[-3:], se[-3:], (0, 1))
            print(f"{b:9s} {'largest 3, + c/L':24s} theta_inf = {coef[0]:.6f} +- {err[0]:.6f}, "
                  f"c = {coef[1]:+.5f} +- {err[1]:.5f}; chi2 = {chi2:.2f} on {dof} dof; "
                  f"pull {(coef[0] - PERIODIC) / err[0]:+.2f}")


if __name__ == "__main__":
    main()
