# Two delays with ratios 1 and 1/2 (tau_1 = h, tau_2 = h/2), fast-varying (no rate bound).
name: two-delays
A0: [[-2, 0], [0, -0.9]]
Ad:
  - [[-1, 0], [-1, -1]]
  - [[-0.3, 0], [-0.3, -0.3]]
ratios: [1.0, 0.5]
variation: fast
method: jensen
