"""The test audit: each one-line change below must make at least one test fail.

The committed tree (``git archive HEAD``) is unpacked into a temporary folder; for each mutant the
one line is changed there, the tests that should catch it run against that copy (PYTHONPATH points
at it, so ``import tdem`` and ``python -m tdem.cli`` take the mutated package), and the line is
put back. Prints a Markdown table (docs/test-audit.md holds the last one).

    python tools/dev/mutants.py            # all mutants
    python tools/dev/mutants.py 1 4        # some of them, by number
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# (what the audit found, file, old line text, new line text, pytest arguments)
MUTANTS = [
    ("every reported force 5 % too high", "tdem/prediction.py",
     "force1 = float(np.sum(evaluation.forces.ravel()[fixed] * self.dofmap.pattern[fixed])) / \\",
     "force1 = 1.05 * float(np.sum(evaluation.forces.ravel()[fixed] * self.dofmap.pattern[fixed])) / \\",
     ["tests/test_outputs.py", "-k", "force"]),
    ("homogenized E 1.5 % too high", "tdem/homogenize.py",
     "return float(force / area / eps_axial), float(np.mean(nus)), residual",
     "return float(1.015 * force / area / eps_axial), float(np.mean(nus)), residual",
     ["tests/test_outputs.py", "-k", "homogenize_scene"]),
    ("crack openings: the absolute jump instead of its positive part", "tdem/cracks.py",
     "return np.maximum(axial_jump(u, lat.beam_nodes[beams], lat.beam_normal[beams]), 0.0)",
     "return np.abs(axial_jump(u, lat.beam_nodes[beams], lat.beam_normal[beams]))",
     ["tests/test_outputs.py", "-k", "crack_table"]),
    ("crack openings: u_j + u_i instead of u_j - u_i", "tdem/lattice.py",
     'return np.einsum("ij,ij->i", u[nodes[:, 1], :d] - u[nodes[:, 0], :d], normal)',
     'return np.einsum("ij,ij->i", u[nodes[:, 1], :d] + u[nodes[:, 0], :d], normal)',
     ["tests/test_outputs.py", "-k", "crack_table"]),
    ("crack normals: the eigenvector of the smallest eigenvalue", "tdem/cracks.py",
     "axis = v[:, -1] * (1 if v[np.argmax(np.abs(v[:, -1])), -1] > 0 else -1)",
     "axis = v[:, 0] * (1 if v[np.argmax(np.abs(v[:, 0])), 0] > 0 else -1)",
     ["tests/test_outputs.py", "-k", "crack_table"]),
    ("--resume: the fragment pin not replayed into the factor", "tdem/prediction.py",
     "                self.factor.update(*term)", "                pass",
     ["tests/test_outputs.py", "-k", "fragment"]),
    ("residual tolerance never triggers a refactorization", "tdem/prediction.py",
     "if res > max(self.residual_tol, 2.0 * st.residual_floor):", "if False:",
     ["tests/test_knobs.py", "-k", "refactor"]),
    ("steel beams 10 % softer (the parallel-link steel term)", "tdem/model.py",
     "ea = np.where(steel, bar.E * a_s, ea)", "ea = np.where(steel, 0.9 * bar.E * a_s, ea)",
     ["tests/test_rebars.py", "-k", "parallel_link_adds"]),
    ("VTU: rotation written from the uy column", "tdem/io.py",
     "rot[:, 2] = u[:, 2]", "rot[:, 2] = u[:, 1]",
     ["tests/test_outputs.py", "-k", "vtu"]),
    ("default scene (`tdem` alone) stops after one event", "tdem/cli.py",
     'return _run(scene, None, "cpu", None, state in ("resumable", "finished"), state == "started")',
     'return _run(scene, None, "cpu", 1, state in ("resumable", "finished"), state == "started")',
     ["tests/test_outputs.py", "-k", "default_scene"]),
    ("`tdem calibrate` calibrates another seed's lattice", "tdem/cli.py",
     "seeds = [args.seed] if args.seed is not None else list(range(1, args.seeds + 1))",
     "seeds = [args.seed + 1] if args.seed is not None else list(range(1, args.seeds + 1))",
     ["tests/test_outputs.py", "-k", "calibrate"]),
    ("`tdem run` of a homogenize scene drops the moduli", "tdem/run.py",
     '"wall_seconds": time.perf_counter() - t0, "seconds_per_event": 0.0} | result',
     '"wall_seconds": time.perf_counter() - t0, "seconds_per_event": 0.0}',
     ["tests/test_outputs.py", "-k", "homogenize_scene"]),
    ("mesh solids: mirror images 20 % too far from the surface", "tdem/geometry.py",
     "2.0 * foot[on] - p[pi[on]]",
     "2.2 * foot[on] - 1.2 * p[pi[on]]",
     ["tests/test_lattice.py", "-k", "mesh"]),
    ("a shipped scene's key refused (link = \"parallel\")", "tdem/scene.py",
     'LINKS = ("replace", "parallel", "composite")', 'LINKS = ("replace", "composite")',
     ["tests/test_outputs.py", "-k", "shipped"]),
    ("fused path: a break's change of b not carried into the forward solve", "tdem/solver.py",
     "c.shape[1], _ptr(cf), None if delta is None else _ptr(delta))",
     "c.shape[1], _ptr(cf), None)",
     ["tests/test_solver.py"]),
    ("resume: the rhs changes before the last refactorization not replayed", "tdem/prediction.py",
     "                self.state.rhs[rows] += delta\n            return", "                pass\n            return",
     ["tests/test_solver.py", "-k", "restore"]),
    ("contact: the closed cracks' forces left out of the reactions and the residual", "tdem/laws/contact.py",
     "np.add.at(ev.forces[:, :dim], lat.beam_nodes[act, 1], push)", "pass",
     ["tests/test_contact.py", "-k", "fresh_factorization or above"]),
    ("contact: no line search (every violator flipped at once)", "tdem/laws/contact.py",
     "    if slope(1.0) <= 0.0:\n        return 1.0", "    if True:\n        return 1.0",
     ["tests/test_contact.py", "-k", "line_search"]),
    ("saw-tooth: the softening line's strain 10 % off", "tdem/model.py",
     "return ratio / (2.0 ** -np.asarray(stage, dtype=np.float64) * (ratio - 1.0) + 1.0)",
     "return 1.1 * ratio / (2.0 ** -np.asarray(stage, dtype=np.float64) * (ratio - 1.0) + 1.0)",
     ["tests/test_softening.py"]),
    ("event kernel: its minimum without the tie tolerance (the exact argmin wins)", "tdem/kernels.py",
     "thr = m * (1.0 + res[3 * nb + nc])",
     "thr = m",
     ["tests/test_beams.py", "-k", "tie_rule"]),
    ("a non-finite unit solution passed on to the kernels", "tdem/prediction.py",
     "if self.tracked_factor().solution_into(u, self._free32):",
     "if self.tracked_factor().solution_into(u, self._free32) and False:",
     ["tests/test_solver.py", "-k", "non_finite"]),
    ("shim: the solve written into u without counting its non-finite values", "tdem/_cholmod.c",
     "bad += !isfinite(v);",
     "bad += 0 * !isfinite(v);",
     ["tests/test_solver.py", "-k", "solution_into"]),
    ("launcher: takes any arrays, whatever their dtype, order or runtime", "tdem/kernels.py",
     "return impl.get_runtime().prog is self.prog and len(args) == len(self.types) and all(",
     "return True or impl.get_runtime().prog is self.prog and len(args) == len(self.types) and all(",
     ["tests/test_beams.py", "-k", "fast_launch"]),
    ("--overwrite removes a user's picture named like tdem's (cracks_mine.png)", "tdem/outdir.py",
     '"renders": (r"cracks_(?:[0-9]+|final)\\.png", r"curve\\.png", r"cracks_3d\\.html")}',
     '"renders": (r"cracks_.*\\.png", r"curve\\.png", r"cracks_3d\\.html")}',
     ["tests/test_errors.py", "-k", "keeps_the_users_files"]),
    ("a part held by a load alone, with a rigid-body mode free, reaches the solver", "tdem/prediction.py",
     "if self._free_modes(parts, self._constrained(parts)):",
     "if self._free_modes(parts, self._constrained(parts)) and not self._loaded(parts):",
     ["tests/test_errors.py", "-k", "separate_solid"]),
    ("a sweep whose every seed is refused leaves its folder behind", "tdem/sweep.py",
     "    if refused:                                 # bad input for every seed: leave nothing\n        _unclaim(out)",
     "    if False:\n        _unclaim(out)",
     ["tests/test_errors.py", "-k", "refused_for_every_seed"]),
    ("a cut-off piece that its load moves rigidly stays the load path", "tdem/prediction.py",
     "return bool(np.linalg.norm(modes @ coef - values) > 1e-9 * np.linalg.norm(values))",
     "return True",
     ["tests/test_reliability.py", "-k", "broken_off"]),
    ("a break-through's last break left out of the fracture energy", "tdem/material.py",
     "stored = 0.0 if separated else f[-1] * d[-1] / 2.0",
     "stored = f[-1] * d[-1] / 2.0",
     ["tests/test_material.py", "-k", "dissipated or tension_summary"]),
    ("an empty cracks VTU written for a snapshot without a broken facet", "tdem/run.py",
     "    if len(broken):                 # no facet: no cracks VTU (meshio reads none without cells)",
     "    if True:",
     ["tests/test_outputs.py", "-k", "pvd_reads"]),
    ("a homogenize run writes no lattice, snapshot or VTU", "tdem/run.py",
     "    _homogenized_state(pipe, out, fields)\n",
     "\n",
     ["tests/test_outputs.py", "-k", "event_0"]),
    ("a crack's mean opening rounded above its max", "tdem/cracks.py",
     "min((a * open_[m]).sum() / a.sum(), top)",
     "(a * open_[m]).sum() / a.sum()",
     ["tests/test_outputs.py", "-k", "pvd_reads"]),
    ("a mesh solid's nuclei mirrored across their closest surface point only", "tdem/geometry.py",
     "planes, plane_owners = _plane_images(self.mesh, points[near], reach)",
     "planes, plane_owners = np.zeros((0, 3)), np.zeros(0, dtype=np.int64)",
     ["tests/test_lattice.py", "-k", "mesh_box"]),
    ("the remeshing correction searched for a bar across the axis", "tdem/homogenize.py",
     "if f0 < tol:            # the remeshing does not stiffen this axis (a bar across it): no correction",
     "if False:",
     ["tests/test_links.py", "-k", "across_the_axis"]),
    ("yielding steel never yields in compression", "tdem/laws/steel.py",
     "eps = np.abs(ev.eps[b])", "eps = np.maximum(ev.eps[b], 0.0)",
     ["tests/test_steel.py", "-k", "compression"]),
    ("saw-tooth: a tooth halves EA and EI but leaves GJ (3D)", "tdem/laws/sawtooth.py",
     "st.ea[e], st.ei[e], st.gj[e] = m.ea[e] * drop, m.ei[e] * drop, m.gj[e] * drop",
     "st.ea[e], st.ei[e], st.gj[e] = m.ea[e] * drop, m.ei[e] * drop, m.gj[e]",
     ["tests/test_softening.py", "-k", "same_share"]),
    ("steel torsion with G = E / (2 (1 - nu))", "tdem/model.py",
     "bar.E / (2.0 * (1.0 + NU_STEEL))", "bar.E / (2.0 * (1.0 - NU_STEEL))",
     ["tests/test_rebars.py", "-k", "twists"]),
    ("sweep statistics: a seed without the field counted as 0", "tdem/sweep.py",
     "vals = [r[key] for r in rows if _numeric(r.get(key))]",
     "vals = [r.get(key, 0) for r in rows if _numeric(r.get(key, 0))]",
     ["tests/test_sweep.py", "-k", "stats"]),
    ("a fragment's broken beams re-marked as fragment beams", "tdem/prediction.py",
     "st.beam_state[inner & (st.beam_state == BeamState.INTACT)] = FRAGMENT",
     "st.beam_state[inner] = FRAGMENT",
     ["tests/test_prediction.py", "-k", "cut_off_block"]),
    ("a disconnecting event counts its restored beam as broken", "tdem/run.py",
     "self.broken_event[ev.beams[:-1]] = ev.index", "self.broken_event[ev.beams] = ev.index",
     ["tests/test_prediction.py", "-k", "until_disconnected"]),
    ("--resume: the pin restored, its particles' pinned marks lost", "tdem/prediction.py",
     'st.labels[:] = ck["labels"]', 'st.labels[:] = ck["labels"]; st.pinned[:] = False',
     ["tests/test_outputs.py", "-k", "fragment"]),
    ("facet law: the cohesive-frictional branch without its friction term", "tdem/traction.py",
     "    s = tau + mu * sn\n", "    s = tau\n",
     ["tests/test_traction.py", "-k", "brute_force"]),
    ("bond slip: the candidate 10 % late (the slip's breakpoint overshot)", "tdem/laws/bond.py",
     "        lam = np.divide(b.target(pred.state.bond_stage), slip, out=np.full(b.count, np.inf),",
     "        lam = np.divide(1.1 * b.target(pred.state.bond_stage), slip, out=np.full(b.count, np.inf),",
     ["tests/test_bond.py", "-k", "brute_force or mc2010_at"]),
    ("event loop: the last law asked wins, not the first event", "tdem/prediction.py",
     "            if c_idx >= 0 and (idx < 0 or _first(c_val, c_idx, val, idx)):",
     "            if c_idx >= 0:",
     ["tests/test_laws.py", "tests/test_steel.py"]),
]


def unpack_head(dest: Path) -> None:
    data = subprocess.run(["git", "archive", "HEAD"], cwd=ROOT, check=True, capture_output=True).stdout
    with tarfile.open(fileobj=BytesIO(data)) as tar:
        tar.extractall(dest, filter="data")
    subprocess.run(["bash", "tools/build_shim.sh"], cwd=dest, check=True)   # the CHOLMOD shim


def mutate(copy: Path, rel: str, old: str, new: str) -> str:
    path = copy / rel
    text = path.read_text()
    if text.count(old) != 1:
        raise SystemExit(f"{rel}: the line to change occurs {text.count(old)} times: {old}")
    path.write_text(text.replace(old, new))
    return text


def run_tests(copy: Path, args: list[str]) -> tuple[int, str]:
    env = dict(os.environ, PYTHONPATH=str(copy), CI="1")
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *args],
                       cwd=copy, env=env, capture_output=True, text=True)
    lines = r.stdout.strip().splitlines()
    failed = [ln.split(" - ")[0].removeprefix("FAILED ") for ln in lines if ln.startswith("FAILED")]
    return r.returncode, (failed[0] if failed else lines[-1] if lines else "no output")


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("numbers", nargs="*", type=int, help=f"mutants to run (1 to {len(MUTANTS)}; default all)")
    pick = p.parse_args(argv).numbers or list(range(1, len(MUTANTS) + 1))
    rows = ["| # | one-line change | file | tests run | result |", "|---|---|---|---|---|"]
    survivors = 0
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp)
        unpack_head(copy)
        where = subprocess.run([sys.executable, "-c", "import tdem; print(tdem.__file__)"],
                               env=dict(os.environ, PYTHONPATH=str(copy)), cwd=copy, capture_output=True,
                               text=True).stdout.strip()
        if not where.startswith(str(copy)):
            raise SystemExit(f"the copy's tdem is not the one imported: {where}")
        rc, line = run_tests(copy, ["tests/test_outputs.py", "-k", "regular_plate"])
        if rc != 0:
            raise SystemExit(f"the unmutated copy fails: {line}")
        for k in pick:
            what, rel, old, new, args = MUTANTS[k - 1]
            text = mutate(copy, rel, old, new)
            t = time.perf_counter()
            if rel.endswith(".c"):                  # the shim is built from it: build again
                subprocess.run(["bash", "tools/build_shim.sh"], cwd=copy, check=True)
            rc, line = run_tests(copy, args)
            (copy / rel).write_text(text)
            if rel.endswith(".c"):
                subprocess.run(["bash", "tools/build_shim.sh"], cwd=copy, check=True)
            caught = rc == 1
            survivors += not caught
            verdict = ("caught by `" if caught else "NOT CAUGHT: `") + line.replace("|", "/") + "`"
            rows.append(f"| {k} | {what.replace('|', '&#124;')} | {rel} | `{' '.join(args)}` | {verdict} "
                        f"({time.perf_counter() - t:.0f} s) |")
            print(rows[-1], flush=True)
    print("\n".join(rows))
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
