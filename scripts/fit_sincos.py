#!/usr/bin/env python3
"""Minimax coefficients of the sine and cosine polynomials in crates/dynamics/src/trig.rs.

sin r = r + r^3 P(r^2) (relative error) and cos r = 1 - r^2/2 + r^4 Q(r^2) (absolute error), P and Q of degree 5,
on |r| <= pi/4, by Lawson's iteratively reweighted least squares on 600 Chebyshev-spaced points in 40-digit
arithmetic (mpmath). Prints the coefficients and the maximum errors; writes them to coef.json.
"""
import mpmath as mp
mp.mp.dps = 40
PI4 = mp.pi/4
N = 600
zs = [ (PI4*mp.cos(mp.pi*(k+0.5)/(2*N)))**2 for k in range(N)]  # z=r^2 in (0, (pi/4)^2], chebyshev-ish
def lawson(target, basis, weight, iters=60):
    n = len(zs); m = len(basis(zs[0]))
    w = [mp.mpf(1)/n]*n
    for it in range(iters):
        A = mp.matrix(n, m); b = mp.matrix(n, 1)
        for i,z in enumerate(zs):
            sw = mp.sqrt(w[i])*weight(z)
            row = basis(z)
            for j in range(m): A[i,j] = row[j]*sw
            b[i] = target(z)*sw
        c, res = mp.qr_solve(A, b)
        errs = [abs((sum(c[j]*basis(z)[j] for j in range(m)) - target(z))*weight(z)) for z in zs]
        tot = sum(w[i]*errs[i] for i in range(n))
        w = [w[i]*errs[i]/tot for i in range(n)]
    return [c[j] for j in range(m)], max(errs)
# sin r = r + r^3 P(z): target P(z) = (sin r - r)/r^3 ; relative error weight: r^3/sin r
def sin_target(z):
    r = mp.sqrt(z); return (mp.sin(r)-r)/r**3
def sin_w(z):
    r = mp.sqrt(z); return r**3/mp.sin(r)
cs, es = lawson(sin_target, lambda z: [z**k for k in range(6)], sin_w)
print("sin coeffs", [mp.nstr(c, 25) for c in cs], "max rel err", mp.nstr(es, 5))
# cos r = 1 - z/2 + z^2 Q(z): target Q = (cos r - 1 + z/2)/z^2; abs error weight z^2
def cos_target(z):
    r = mp.sqrt(z); return (mp.cos(r) - 1 + z/2)/z**2
cc, ec = lawson(cos_target, lambda z: [z**k for k in range(6)], lambda z: z**2)
print("cos coeffs", [mp.nstr(c, 25) for c in cc], "max abs err", mp.nstr(ec, 5))
import json
json.dump({"sin":[float(c) for c in cs], "cos":[float(c) for c in cc]}, open('coef.json','w'))
