# Example 2.6 of the thesis: four double integrators tracking a dual-frequency
# harmonic oscillator; agents 1 and 2 each see half of w, agent 3 relays, agent 4 is passive.
name: thesis-ch2
description: Example 2.6 (Section 2.6), Laplacian and gains as printed in the thesis.
leader:
  S: [[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 0, -2], [0, 0, 2, 0]]
defaults:
  A: [[0, 1], [0, 0]]
  B: [[0], [1]]
  C: [[1, 0]]
  D: [[0]]
  E: [[0, 0, 0, 0], [1, 0, 1, 0]]
  F: [[0, 1, 0, 1]]
  Cx: [[1, 0]]          # not printed in the thesis; position measurement, consistent with H = [-8,-4]^T
agents:
  - Cw: [[1, 0, 0, 0], [0, 1, 0, 0]]
  - Cw: [[0, 0, 1, 0], [0, 0, 0, 1]]
  - {}                  # active relay, Cw_3 = 0
  - {}                  # passive agent 4
graph:
  # the Laplacian printed in Section 2.6 (rows: agent i listens to j where l_ij = -1)
  laplacian:
    - [0, 0, 0, 0, 0]
    - [-1, 2, -1, 0, 0]
    - [-1, 0, 2, -1, 0]
    - [0, -1, 0, 1, 0]
    - [0, 0, 0, -1, 1]
thesis_gains:
  K1: [[-8, -4]]
  H: [[-8], [-4]]
  # printed 2x4 in the thesis; the observer (2.4) needs q x p_i = 4x2, so stored transposed
  G: [[[1, 0], [0, 1], [1, 0], [0, 0]], [[0, 0], [0, 0], [1, 0], [0, 1]], null, null]
  P: [[1.5, 0, 0, 0], [0, 1.5, 0, 0], [0, 0, 1.5, 0], [0, 0, 0, 1.5]]
design:
  mu: 1.0
