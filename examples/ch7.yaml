# Thesis Example 7.4: three observers (7.3) on a directed cycle, time-varying delays.
# `lmicoop design examples/ch7.yaml --out ch7.json` certifies the largest delay scale of the
# observer error (7.4) for the thesis's gains (thesis bound (7.11): D_bar = 0.0106).
kind: delay-network
name: thesis Ex. 7.4
description: >
  Data of Examples 6.5 / 7.4: S = blkdiag([[0,-1],[1,0]], [[0,-2],[2,0]]), double-integrator
  followers e = x1 - (w1 + w3), C_w1 = [I 0], C_w2 = [0 I], C_w3 = 0, leader -> agents 1, 2,
  cycle 2 -> 1, 3 -> 2, 1 -> 3; delay functions after (7.29), bound D = 0.01 on every link;
  tau12 = tau21 ... are one function per pair, tau10 = tau20.
leader:
  S: [[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 0, -2], [0, 0, 2, 0]]
defaults:
  A: [[0, 1], [0, 0]]
  B: [[0], [1]]
  C: [[1, 0]]
  D: 0
  E: [[0, 0, 0, 0], [0, 0, 0, 0]]
  F: [[-1, 0, -1, 0]]
agents:
  - {Cw: [[1, 0, 0, 0], [0, 1, 0, 0]]}
  - {Cw: [[0, 0, 1, 0], [0, 0, 0, 1]]}
  - {Cw: [[0, 0, 0, 0], [0, 0, 0, 0]]}
graph:
  edges: [[0, 1], [0, 2], [2, 1], [3, 2], [1, 3]]   # (source, target): target listens to source
delays:
  h: 0.01                       # D = 0.01 on every link
  edges:                        # [source, target, h, group]: one delay function per group
    - [2, 1, 0.01, tau12]
    - [3, 2, 0.01, tau23]
    - [1, 3, 0.01, tau31]
  measurements:                 # [agent, h, group]: tau10 = tau20
    - [1, 0.01, tau10]
    - [2, 0.01, tau10]
  variation: fast               # no rate bound (the thesis's delays are discontinuous-ready)
gains:                          # the thesis's gains (6.58), mu = 0.06
  mu: 0.06
  G:
    - [[1, 0], [0, 1], [0, 0], [0, 0]]
    - [[0, 0], [0, 0], [1, 0], [0, 1]]
    - [[0, 0], [0, 0], [0, 0], [0, 0]]
  K1: [[-8, -4]]
thesis_gains:
  mu: 0.06
  G:
    - [[1, 0], [0, 1], [0, 0], [0, 0]]
    - [[0, 0], [0, 0], [1, 0], [0, 1]]
    - [[0, 0], [0, 0], [0, 0], [0, 0]]
design:
  certify: max                  # the largest certified delay scale h (every link <= h)
