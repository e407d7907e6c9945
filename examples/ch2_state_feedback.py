"""Example 2.6 of the thesis, top to bottom: problem -> checks -> design -> certificate ->
verify -> simulate -> plots.  Run:  .venv/bin/python examples/ch2_state_feedback.py
"""

from pathlib import Path

import numpy as np

import lmicoop as lc

out = Path("out/example_script")
out.mkdir(parents=True, exist_ok=True)

# 1. The problem: leader w' = S w (two harmonic oscillators, 1 and 2 rad/s) ...
S = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 0, -2], [0, 0, 2, 0]], dtype=float)
leader = lc.Exosystem(S)

# ... four double integrators; agent 1 sees (w1, w2), agent 2 sees (w3, w4), agents 3, 4 nothing.
A = [[0, 1], [0, 0]]
B = [[0], [1]]
C = [[1, 0]]
E = [[0, 0, 0, 0], [1, 0, 1, 0]]
F = [[0, 1, 0, 1]]
Cw = [np.hstack([np.eye(2), np.zeros((2, 2))]), np.hstack([np.zeros((2, 2)), np.eye(2)]),
      None, None]
agents = [lc.Agent(A=A, B=B, C=C, D=0, E=E, F=F, Cw=c, Cx=[[1, 0]]) for c in Cw]

# ... and the digraph of Fig. 2.1: (source, target, weight) means "target listens to source".
graph = lc.Digraph.from_edges(4, [(0, 1, 1.0), (2, 1, 1.0), (0, 2, 1.0), (3, 2, 1.0),
                                  (1, 3, 1.0), (3, 4, 1.0)])
problem = lc.CORP(leader, agents, graph, name="example-2.6")

# 2. Assumptions 2.3.1-2.3.5: each passes or says why not.
report = lc.check(problem)
print(report)

# 3. Design: K1 by an LMI, K2 from the regulator equations, G_i and P for Lemma 2.4.3.
design = lc.design_corp(problem, feedback="state", mu=1.0)
for i, g in enumerate(design.gains, start=1):
    print(f"agent {i}: K1 = {g['K1'].round(3)}, K2 = {g['K2'].round(3)}")

# 4. The certificate: claims with evidence, re-checked without any solver.
path = design.certificate.save(out / "cert.json")
print(lc.Certificate.load(path).verify(mode="exact").summary())

# 5. Simulation: the regulated error must stay under the certified envelope.
traj = lc.simulate(design, t_final=40.0)
print(traj.check)

from lmicoop.plots import save_all  # noqa: E402

print("plots:", [str(p) for p in save_all(traj, out)])
