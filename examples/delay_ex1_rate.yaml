# Ex1 with a time-varying delay tau(t) in [0, h], tau' <= 0.5 (Park, Ko & Jeong 2011: 2.33).
name: Ex1-rate
A0: [[-2, 0], [0, -0.9]]
Ad: [[[-1, 0], [-1, -1]]]
variation: rate
rate: 0.5
method: jensen
h_max: 4.0
