# Benchmark Ex1 (Fridman & Shaked 2002; Seuret & Gouaisbaut 2013/2015):
# x' = A0 x + A1 x(t - h).  Exact delay margin 6.172581.
#   lmicoop delay-margin examples/delay_ex1.yaml
#   lmicoop certify-delay examples/delay_ex1.yaml --out ex1.json
name: Ex1
A0: [[-2, 0], [0, -0.9]]
Ad:
  - [[-1, 0], [-1, -1]]
variation: constant
method: bessel-legendre
order: 2
