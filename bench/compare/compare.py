#!/usr/bin/env python3
"""Side-by-side timing of nashflow against Python ODE solvers on the *same* scenario.

Reads a scenario file, has nashflow resolve it (``scenario.resolved.toml`` lists every edge
and value, so this script needs none of nashflow's generators), builds the closed loop (csys)
with numpy from the resolved file alone, and times at the same rtol/atol:

- scipy ``solve_ivp``: RK45, DOP853, and (up to --implicit-max states) BDF, Radau, LSODA;
- SUNDIALS CVODE through scikit-sundae: BDF with a dense direct solver (up to
  --implicit-max states) and BDF with matrix-free GMRES;
- diffrax: Tsit5 and Kvaerno5 (JIT compilation timed separately and excluded);
- nashflow itself (``nashflow run`` with each of its solvers, recording only the first and
  last samples as the Python runs return only the final state), in the same session; its time
  is summary.json's ``solver.wall_seconds`` (the integration, as for the Python rows).

Every result is checked against a tight-tolerance nashflow reference (final decisions,
relative max error); the table gives wall times (integration only, median of --repeat runs)
and the ratio to the fastest nashflow solver.

Supported: market games with integrator dynamics (paper Example 2 and the ring family of
bench/scenarios), state- and output-based laws, any n and m.

Usage: python bench/compare/compare.py SCENARIO [--set KEY=VALUE ...] [--repeat 3]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib

import numpy as np
import scipy.sparse as sp
from scipy.integrate import solve_ivp

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
NASHFLOW = os.path.join(REPO, "target", "release", "nashflow")


def nashflow_run(scenario, sets, out):
    args = [NASHFLOW, "run", scenario, "--out", out, "--force", "--no-plots"]
    for s in sets:
        args += ["--set", s]
    subprocess.run(args, check=True, capture_output=True)
    with open(os.path.join(out, "summary.json")) as f:
        return json.load(f)


class ClosedLoop:
    """(csys) / (csys1) from a resolved scenario, in nashflow's state layout."""

    def __init__(self, sc):
        g, d, a = sc["game"], sc["dynamics"], sc["algorithm"]
        if g["kind"] != "market" or d["kind"] != "integrator":
            sys.exit("compare.py supports market games with integrator dynamics only")
        N = sc["graph"]["nodes"]
        m = g.get("dim", 1)
        n = d["order"]
        self.N, self.m, self.n = N, m, n
        rows, cols, vals = [], [], []
        for e in sc["graph"]["edges"]:
            if isinstance(e, str):
                j, i = (int(s) for s in e.split("->"))
                w = 1.0
            else:
                j, i, w = e["from"], e["to"], e.get("weight", 1.0)
            rows.append(i - 1)
            cols.append(j - 1)
            vals.append(w)
        self.A = sp.csr_matrix((vals, (rows, cols)), shape=(N, N))
        self.Ad = self.A.toarray()
        self.deg = self.Ad.sum(axis=1)
        c = g["cost"]
        self.b, self.c = np.array(c["b"], float), np.array(c["c"], float)
        self.p0, self.p1 = g["price"]["p0"], g["price"]["p1"]
        self.a1, self.a2, self.a3, eps = a["alpha1"], a["alpha2"], a["alpha3"], a["eps"]
        self.k = np.array(a.get("k", []), float)  # the resolved scenario always lists k
        self.u_coeff = np.array([eps ** (n - l) * self.k[l - 1] for l in range(1, n)])
        self.y_coeff = np.array([eps ** (1 - l) * self.k[l - 1] for l in range(1, n)])
        self.y_grad = self.a1 / eps ** (n - 1)
        self.output = a["kind"] == "output"
        if self.output:
            self.r = eps / a["mu"]
            self.beta = np.array(a["beta"], float)
            self.pw = np.array([self.r**l for l in range(n)])
        self.sizes = [N * n * m, N * m, N * N * m, N * n * m if self.output else 0]
        self.len = sum(self.sizes)
        ini = sc["initial"]
        y0 = np.zeros(self.len)
        X, Y, E, O = self.split(y0)
        X[:, 0, :] = np.array(ini["x"], float)
        for l, block in enumerate(ini.get("derivatives", []), start=1):
            X[:, l, :] = np.array(block, float)
        if "y" in ini:
            Y[:] = np.array(ini["y"], float)
        if ini.get("estimates", "zero") == "true":
            E[:] = X[None, :, 0, :]
        if self.output:
            start = ini.get("observer", "measured")
            for l in range(n):
                z = X[:, l, :] if (start == "measured" and l == 0) else 0.0
                O[:, l, :] = (z - X[:, l, :]) / self.pw[l]
        self.y0 = y0

    def split(self, s):
        N, n, m = self.N, self.n, self.m
        o = np.cumsum([0] + self.sizes)
        X = s[o[0]:o[1]].reshape(N, n, m)
        Y = s[o[1]:o[2]].reshape(N, m)
        E = s[o[2]:o[3]].reshape(N, N, m)
        O = s[o[3]:o[4]].reshape(N, n, m) if self.output else None
        return X, Y, E, O

    def rhs(self, t, s, out=None):
        N, n, m = self.N, self.n, self.m
        if out is None:
            out = np.empty_like(s)
        X, Y, E, O = self.split(s)
        dX, dY, dE, dO = self.split(out)
        x = X[:, 0, :]
        idx = np.arange(N)
        others = E.sum(axis=1) - E[idx, idx, :]
        grad = self.b[:, None] + (2 * self.c[:, None] + self.p1) * x - self.p0 \
            + self.p1 * (x + others)
        D = X if not self.output else X + self.pw[None, :, None] * O
        u = -self.a1 * grad - self.a2 * Y
        ydot = self.y_grad * grad
        for l in range(1, n):
            u -= self.u_coeff[l - 1] * D[:, l, :]
            ydot += self.y_coeff[l - 1] * D[:, l, :]
        dX[:, : n - 1, :] = X[:, 1:, :]
        dX[:, n - 1, :] = u
        dY[:] = ydot
        flat = E.reshape(N, N * m)
        dE[:] = -self.a3 * (
            self.deg[:, None, None] * E
            - (self.A @ flat).reshape(N, N, m)
            + self.Ad[:, :, None] * (E - x[None, :, :])
        )
        if self.output:
            r, b = self.r, self.beta
            for l in range(1, n):
                dO[:, l - 1, :] = r * (O[:, l, :] - b[l - 1] * O[:, 0, :])
            dO[:, n - 1, :] = -r * b[n - 1] * O[:, 0, :] - u / self.pw[n - 1]
        return out

    def decisions(self, s):
        return self.split(s)[0][:, 0, :].ravel()


def timed(fn, repeat):
    times, result = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
        if times[-1] > 20:  # one long run is enough
            break
    return statistics.median(times), result


def scipy_solver(cl, method, t_end, rtol, atol):
    def go():
        r = solve_ivp(cl.rhs, (0, t_end), cl.y0, method=method, rtol=rtol, atol=atol)
        if not r.success:
            raise RuntimeError(r.message)
        return cl.decisions(r.y[:, -1]), f"{len(r.t) - 1} steps, {r.nfev} rhs"
    return go


def cvode_solver(cl, linsolver, t_end, rtol, atol):
    from sksundae.cvode import CVODE

    def f(t, y, yp):
        cl.rhs(t, y, yp)

    opts = dict(method="BDF", rtol=rtol, atol=atol, linsolver=linsolver, max_num_steps=10**7)
    if linsolver == "gmres":
        opts["krylov_dim"] = 30

    def go():
        r = CVODE(f, **opts).solve([0.0, t_end], cl.y0)
        if not r.success:
            raise RuntimeError(r.message)
        return cl.decisions(r.y[-1]), f"{r.nfev} rhs"
    return go


def diffrax_solver(cl, name, t_end, rtol, atol):
    import jax
    jax.config.update("jax_enable_x64", True)
    import diffrax
    import jax.numpy as jnp

    N, n, m = cl.N, cl.n, cl.m
    Ad = jnp.array(cl.Ad)
    deg = jnp.array(cl.deg)
    b, c = jnp.array(cl.b), jnp.array(cl.c)
    sizes = np.cumsum([0] + cl.sizes)

    def rhs(t, s, args):
        X = s[sizes[0]:sizes[1]].reshape(N, n, m)
        Y = s[sizes[1]:sizes[2]].reshape(N, m)
        E = s[sizes[2]:sizes[3]].reshape(N, N, m)
        x = X[:, 0, :]
        diag = jnp.einsum("iik->ik", E)
        grad = b[:, None] + (2 * c[:, None] + cl.p1) * x - cl.p0 + cl.p1 * (x + E.sum(1) - diag)
        if cl.output:
            O = s[sizes[3]:sizes[4]].reshape(N, n, m)
            D = X + jnp.array(cl.pw)[None, :, None] * O
        else:
            D = X
        u = -cl.a1 * grad - cl.a2 * Y
        ydot = cl.y_grad * grad
        for l in range(1, n):
            u = u - cl.u_coeff[l - 1] * D[:, l, :]
            ydot = ydot + cl.y_coeff[l - 1] * D[:, l, :]
        dX = jnp.concatenate([X[:, 1:, :], u[:, None, :]], axis=1)
        dE = -cl.a3 * (deg[:, None, None] * E - (Ad @ E.reshape(N, N * m)).reshape(N, N, m)
                       + Ad[:, :, None] * (E - x[None, :, :]))
        parts = [dX.ravel(), ydot.ravel(), dE.ravel()]
        if cl.output:
            r, be = cl.r, cl.beta
            dO = [r * (O[:, l, :] - be[l - 1] * O[:, 0, :]) for l in range(1, n)]
            dO.append(-r * be[n - 1] * O[:, 0, :] - u / cl.pw[n - 1])
            parts.append(jnp.stack(dO, axis=1).ravel())
        return jnp.concatenate(parts)

    solver = {"Tsit5": diffrax.Tsit5(), "Kvaerno5": diffrax.Kvaerno5()}[name]
    term = diffrax.ODETerm(rhs)
    ctrl = diffrax.PIDController(rtol=rtol, atol=atol)

    @jax.jit
    def solve(y0):
        sol = diffrax.diffeqsolve(term, solver, 0.0, t_end, None, y0, stepsize_controller=ctrl,
                                  max_steps=10**6, saveat=diffrax.SaveAt(t1=True))
        return sol.ys[-1], sol.stats["num_accepted_steps"], sol.stats["num_steps"]

    y0 = jnp.array(cl.y0)
    t0 = time.perf_counter()
    compiled = solve.lower(y0).compile()
    jit_seconds = time.perf_counter() - t0

    def go():
        y, accepted, steps = compiled(y0)
        y = y.block_until_ready()
        return (cl.decisions(np.asarray(y)),
                f"{int(accepted)} steps ({int(steps) - int(accepted)} rejected)")
    go.jit_seconds = jit_seconds
    return go


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario")
    p.add_argument("--set", action="append", default=[], dest="sets")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--implicit-max", type=int, default=3000,
                   help="largest system given dense-Jacobian solvers (default 3000 states)")
    p.add_argument("--skip", action="append", default=[],
                   help='skip a solver by its table name, e.g. --skip "scipy Radau"')
    p.add_argument("--json", help="also write the table as JSON here")
    args = p.parse_args()
    if not os.path.exists(NASHFLOW):
        sys.exit(f"build nashflow first: cargo build --release ({NASHFLOW} missing)")
    work = tempfile.mkdtemp(prefix="nashflow-compare-")
    base = nashflow_run(args.scenario, args.sets, os.path.join(work, "resolve"))
    resolved = os.path.join(work, "resolve", "scenario.resolved.toml")
    with open(resolved, "rb") as f:
        sc = tomllib.load(f)
    sim = sc["simulation"]
    t_end, rtol, atol = sim["t_end"], sim["rtol"], sim["atol"]
    cl = ClosedLoop(sc)
    ref = nashflow_run(resolved, ["simulation.rtol=1e-11", "simulation.atol=1e-13",
                                  "simulation.solver=dopri5"], os.path.join(work, "ref"))
    x_ref = np.array(ref["final"]["x"]).ravel()
    scale = np.abs(x_ref).max()
    print(f"{sc['scenario']['name']}: N = {cl.N}, n = {cl.n}, m = {cl.m}, {cl.len} states, "
          f"t = 0 → {t_end}, rtol = {rtol}, atol = {atol}")
    # the numpy closed loop reproduces nashflow's: a tight scipy run must land on the reference
    rows = []

    def record(name, seconds, x, extra=""):
        err = float(np.abs(x - x_ref).max() / scale)
        rows.append(dict(solver=name, seconds=seconds, error=err, note=extra))
        print(f"  {name:<28} {seconds:9.4f} s   final error {err:.1e} {extra}", flush=True)

    nash = {}
    for solver in ["dopri5", "bdf_krylov", "tr_bdf2_krylov", "bdf", "tsit45"]:
        if solver in args.skip or (solver in ("bdf", "tsit45") and cl.len > args.implicit_max):
            continue
        # the Python solvers return only the final state: nashflow records only t = 0 and t_end
        sets = [f"simulation.solver={solver}", "simulation.samples=2"]
        runs = [nashflow_run(resolved, sets, os.path.join(work, solver))
                for _ in range(args.repeat)]
        secs = statistics.median(r["solver"]["wall_seconds"] for r in runs)
        s = runs[0]["solver"]
        nash[solver] = secs
        record(f"nashflow {solver}", secs, np.array(runs[0]["final"]["x"]).ravel(),
               f"({s['steps']} steps, {s['rhs_evaluations']} rhs, {s['jvp_evaluations']} jvp)")
    candidates = [("scipy RK45", lambda: scipy_solver(cl, "RK45", t_end, rtol, atol)),
                  ("scipy DOP853", lambda: scipy_solver(cl, "DOP853", t_end, rtol, atol))]
    if cl.len <= args.implicit_max:
        candidates += [(f"scipy {m}", (lambda m=m: scipy_solver(cl, m, t_end, rtol, atol)))
                       for m in ("BDF", "Radau", "LSODA")]
        candidates.append(("CVODE BDF dense", lambda: cvode_solver(cl, "dense", t_end, rtol, atol)))
    candidates.append(("CVODE BDF GMRES", lambda: cvode_solver(cl, "gmres", t_end, rtol, atol)))
    candidates += [("diffrax Tsit5", lambda: diffrax_solver(cl, "Tsit5", t_end, rtol, atol)),
                   ("diffrax Kvaerno5", lambda: diffrax_solver(cl, "Kvaerno5", t_end, rtol, atol))]
    for name, make in candidates:
        if name in args.skip:
            continue
        try:
            go = make()
            seconds, (x, work) = timed(go, args.repeat)
            extra = f"({work}"
            extra += f"; JIT {go.jit_seconds:.2f} s excluded)" if hasattr(go, "jit_seconds") else ")"
            record(name, seconds, x, extra)
        except Exception as e:  # a solver that fails is reported, not hidden
            rows.append(dict(solver=name, seconds=None, error=None, note=f"failed: {e}"))
            print(f"  {name:<28} failed: {e}", flush=True)
    fastest_ours = min(nash.values())
    ok = [r for r in rows if r["seconds"] is not None and not r["solver"].startswith("nashflow")
          and r["error"] <= 1e-3]
    print("\n| solver | wall (s) | final error | work | × fastest nashflow |\n|---|---|---|---|---|")
    for r in rows:
        if r["seconds"] is None:
            print(f"| {r['solver']} | — | — | — | {r['note']} |")
        else:
            work = r["note"].strip("()").split("; JIT")[0]
            print(f"| {r['solver']} | {r['seconds']:.4f} | {r['error']:.1e} | {work} | "
                  f"{r['seconds'] / fastest_ours:.1f} |")
    if ok:
        best = min(ok, key=lambda r: r["seconds"])
        print(f"\nfastest Python anchor: {best['solver']} {best['seconds']:.4f} s; fastest nashflow "
              f"{fastest_ours:.4f} s: nashflow is {best['seconds'] / fastest_ours:.1f}× faster")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(scenario=sc["scenario"]["name"], states=cl.len, rows=rows), f, indent=1)


if __name__ == "__main__":
    main()
