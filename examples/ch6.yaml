# Thesis Example 6.5, case tau1 = tau2 = 1.2: three predictor observers (6.3), constant delays.
# `lmicoop design examples/ch6.yaml --out ch6.json` certifies the largest low gain mu of the
# observer error (6.17) at these delays (thesis: mu_bar = 0.0147, mu = 0.014 used).
kind: delay-network
name: thesis Ex. 6.5 (tau1 = tau2 = 1.2)
description: >
  Data of Example 6.5: S = blkdiag([[0,-1],[1,0]], [[0,-2],[2,0]]), double-integrator
  followers e = x1 - (w1 + w3), C_w1 = [I 0], C_w2 = [0 I], C_w3 = 0, leader -> agents 1, 2,
  cycle 2 -> 1, 3 -> 2, 1 -> 3; inter-agent delay tau1 = 1.2, measurement delay tau2 = 1.2,
  predictor factors e^{tau S} in the observer (6.3). For the second case (tau1 = 0.8)
  set the three edge delays to 0.8.
observer: predictor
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
  edges:                        # tau1: inter-agent communication
    - [2, 1, 1.2]
    - [3, 2, 1.2]
    - [1, 3, 1.2]
  measurements:                 # tau2: leader measurements
    - [1, 1.2]
    - [2, 1.2]
  variation: constant           # the predictor needs known constant delays
gains:                          # the thesis's gains (6.58); mu = 0.014 for simulation
  mu: 0.014
  G:
    - [[1, 0], [0, 1], [0, 0], [0, 0]]
    - [[0, 0], [0, 0], [1, 0], [0, 1]]
    - [[0, 0], [0, 0], [0, 0], [0, 0]]
  K1: [[-8, -4]]
thesis_gains:
  mu: 0.014
  G:
    - [[1, 0], [0, 1], [0, 0], [0, 0]]
    - [[0, 0], [0, 0], [1, 0], [0, 1]]
    - [[0, 0], [0, 0], [0, 0], [0, 0]]
design:
  certify: gain                 # largest certified mu at these delays
  method: bessel-legendre
  order: 2
  mu_max: 1.0
