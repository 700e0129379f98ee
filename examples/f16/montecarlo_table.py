"""Monte-Carlo of the three cases x {LQR, LQR + MRAC} on the full and the polynomial model.

Usage: python examples/f16/montecarlo_table.py [--random N] [--grid K] [--cases 1,2,3]

Prints, per case and controller and model, the maximum terminal cost
J = (r - alpha(T))^2 (rad^2), the trajectories that diverge or leave X, the
time taken, and the paper's Monte-Carlo maximum beside it. Takes about
5 minutes for the 11 x 11 grid on one core.
"""

from __future__ import annotations

import argparse

from sosvv.f16.cases import CONTROLLERS, build_case
from sosvv.f16.montecarlo import grid_samples, monte_carlo, random_samples


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", type=int, default=11, help="points per wide axis of X0")
    ap.add_argument("--random", type=int, default=0, help="also N uniform samples of X0")
    ap.add_argument("--cases", default="1,2,3")
    ap.add_argument("--step", type=float, default=1e-3)
    args = ap.parse_args()
    print(
        f"{'case':>4} {'ctrl':>5} {'model':>6} {'sample':>8} {'max J':>10} {'div':>4} "
        f"{'left X':>6} {'s':>6} {'paper MC':>10}"
    )
    for case in (int(c) for c in args.cases.split(",")):
        for controller in CONTROLLERS:
            cs = build_case(case, controller)
            wide = [args.grid if hi - lo > 1e-2 else 1 for lo, hi in cs.X0]
            samples = [("grid", grid_samples(cs.X0, wide))]
            if args.random:
                samples.append(("random", random_samples(cs.X0, args.random, seed=case)))
            for label, model in (("full", cs.full_model), ("poly", cs.poly_model)):
                for sname, X0 in samples:
                    r = monte_carlo(model, X0, step=args.step)
                    print(
                        f"{case:>4} {controller:>5} {label:>6} {sname + str(X0.shape[1]):>8} "
                        f"{r.max_cost:>10.3e} {r.n_diverged:>4} {r.n_left_box:>6} "
                        f"{r.seconds:>6.1f} {cs.paper.monte_carlo_max:>10.3e}",
                        flush=True,
                    )


if __name__ == "__main__":
    main()
