# A small sweep: observer gain mu and random graphs, each point designed, certified and simulated.
#   .venv/bin/lmicoop sweep examples/sweep_mu.yaml --out out/sweep
name: mu-and-graphs
mode: grid
problem:
  N: 20
  passive_fraction: 0.2
  t_final: 10.0
parameters:
  mu: [0.5, 1.0, 2.0]
  seed: {range: [0, 3]}
tasks: [design, simulation]
outputs: {format: csv, plots: true}
