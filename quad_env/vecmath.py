"""Branch-free exp, log, asin and cos that the compiler can vectorise.

The libm calls behind ``math.exp``/``math.log``/``math.asin`` are scalar: a loop over a
block of drones that calls them runs one drone at a time. These versions use only
arithmetic, comparisons-as-selects and bit manipulation, so LLVM turns a loop of them into
SIMD code (8 lanes with AVX-512), several times faster per element, and the same function
gives bit-identical results in scalar and vector code. They follow fdlibm's algorithms
(e_exp.c range reduction with a degree-13 Taylor polynomial, e_log.c, e_asin.c, and
FreeBSD's k_cos.c/k_sin.c after a three-part Cody-Waite reduction by pi/2) and are accurate
to about 1 ulp on their domains (tests compare them with numpy). Their polynomials are
evaluated with fused multiply-adds (:func:`fma`, one rounding per step: shorter and more
accurate than a multiply and an add), and they convert between doubles and integers through
the bits of 2^52-shifted doubles, since AVX2 has no vector instruction for those conversions.

Domains: ``fast_exp`` saturates outside [-708, 709] (returns ~1e-308 / ~8e307 instead of
0 / inf); ``fast_log`` is for finite x > 0; ``fast_asin`` is for 0 <= x <= 1;
``fast_cos`` for |x| <= :data:`COS_LIMIT` (its reduction by pi/2 is exact up to there; beyond it
the lane helpers of the callers fall back to libm, see :func:`cos_product_lanes`).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

LOG2E = 1.4426950408889634
LN2_HI = 6.93147180369123816490e-01
LN2_LO = 1.90821492927058770002e-10
SQRT2 = 1.4142135623730951

# fdlibm e_log.c minimax coefficients of log(1+f) = 2s + s R(s^2).
LG1 = 6.666666666666735130e-01
LG2 = 3.999999999940941908e-01
LG3 = 2.857142874366239149e-01
LG4 = 2.222219843214978396e-01
LG5 = 1.818357216161805012e-01
LG6 = 1.531383769920937332e-01
LG7 = 1.479819860511658591e-01

# fdlibm e_asin.c rational approximation of (asin(x) - x) / x^3 in x^2.
PIO2_HI = 1.57079632679489655800e+00
PIO2_LO = 6.12323399573676603587e-17
PIO4_HI = 7.85398163397448278999e-01
PS0 = 1.66666666666666657415e-01
PS1 = -3.25565818622400915405e-01
PS2 = 2.01212532134862925881e-01
PS3 = -4.00555345006794114027e-02
PS4 = 7.91534994289814532176e-04
PS5 = 3.47933107596021167570e-05
QS1 = -2.40339491173441421878e+00
QS2 = 2.02094576023350569471e+00
QS3 = -6.88283971605453293030e-01
QS4 = 7.70381505559019352791e-02

MANTISSA_MASK = np.uint64(0x000FFFFFFFFFFFFF)
ONE_EXPONENT = np.uint64(0x3FF0000000000000)
TWO52 = 4503599627370496.0
TWO52_BITS = np.uint64(0x4330000000000000)  # the bits of 2^52
HIGH_WORD_MASK = np.uint64(0xFFFFFFFF00000000)

# fdlibm's three 33-bit parts of pi/2 and the tails of the last two (e_rem_pio2.c); n * pio2_k is exact for
# |n| < 2^20, so the reduction below is exact to the double tail for |x| <= COS_LIMIT.
INV_PIO2 = 6.36619772367581382433e-01
PIO2_1 = 1.57079632673412561417e+00
PIO2_2 = 6.07710050630396597660e-11
PIO2_2T = 2.02226624879595063154e-21
PIO2_3 = 2.02226624871116645580e-21
PIO2_3T = 8.47842766036889956997e-32
COS_LIMIT = 1.0e6
ROUND_SHIFTER = 6755399441055744.0  # 1.5 * 2^52: x + it - it rounds x to an integer (|x| < 2^51)
EXP_SHIFTER = 1023.0 + ROUND_SHIFTER  # the exponent bias + 1.5 * 2^52 (fast_exp's scale)

# FreeBSD k_cos.c and k_sin.c minimax coefficients on [-pi/4, pi/4].
C1 = 4.16666666666666019037e-02
C2 = -1.38888888888741095749e-03
C3 = 2.48015872894767294178e-05
C4 = -2.75573143513906633035e-07
C5 = 2.08757232129817482790e-09
C6 = -1.13596475577881948265e-11
S1 = -1.66666666666666324348e-01
S2 = 8.33333333332248946124e-03
S3 = -1.98412698298579493134e-04
S4 = 2.75573137070700676789e-06
S5 = -2.50507602534068634195e-08
S6 = 1.58969099521155010221e-10


@intrinsic
def fma(typingctx, a, b, c):
    """a * b + c with one rounding (llvm.fma: one instruction on FMA hardware, in scalar and
    vector code alike, so a kernel gives the same bits in both)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, [context.cast(builder, v, t, types.float64) for v, t in zip(args, signature.args)])
    return sig, codegen


# Plain compiled functions: LLVM inlines them into the loops that call them (and vectorises
# those loops); numba-level inlining would only add compile time.
kernel = numba.njit(cache=True, nogil=True, error_model="numpy")


@kernel
def fast_exp(x):
    """e^x, ~1 ulp, for x in [-708, 709] (saturating outside)."""
    x = min(max(x, -708.0), 709.0)
    k = np.floor(x * LOG2E + 0.5)
    r = (x - k * LN2_HI) - k * LN2_LO
    # The Taylor polynomial of degree 13: its high-order part q (r^3 and up) by Estrin's scheme,
    # a shorter chain of dependent operations whose rounding errors r^3 scales down; the
    # leading terms 1 + r (1 + r (1/2 + r q)) by Horner's
    r2 = r * r
    r4 = r2 * r2
    a0 = fma(1.0 / 24.0, r, 1.0 / 6.0)
    a1 = fma(1.0 / 720.0, r, 1.0 / 120.0)
    a2 = fma(1.0 / 40320.0, r, 1.0 / 5040.0)
    a3 = fma(1.0 / 3628800.0, r, 1.0 / 362880.0)
    a4 = fma(1.0 / 479001600.0, r, 1.0 / 39916800.0)
    q = fma(fma(fma(1.0 / 6227020800.0, r2, a4), r4, fma(a3, r2, a2)), r4, fma(a1, r2, a0))
    p = fma(fma(fma(q, r, 0.5), r, 1.0), r, 1.0)
    # 2^k from the bits of k + 1023 + 1.5 * 2^52 (exact for the integer k), shifted into the
    # exponent field: no double-to-integer conversion, which AVX2 has no vector instruction for
    scale = np.uint64(np.float64(k + EXP_SHIFTER).view(np.uint64) << np.uint64(52)).view(np.float64)
    return p * scale


@kernel
def fast_log(x):
    """Natural logarithm of a finite x > 0 (subnormals included), ~1 ulp."""
    tiny = x < 2.2250738585072014e-308
    x = x * 18014398509481984.0 if tiny else x  # 2^54
    bits = np.float64(x).view(np.uint64)
    # the biased exponent as a double, exactly, through the bits of 2^52 + it (no integer-to-
    # double conversion, which AVX2 has no vector instruction for)
    biased = np.uint64((bits >> np.uint64(52)) | TWO52_BITS).view(np.float64) - TWO52
    m = np.uint64((bits & MANTISSA_MASK) | ONE_EXPONENT).view(np.float64)  # in [1, 2)
    big = m > SQRT2
    m = 0.5 * m if big else m
    k = (biased - (1023.0 + 54.0 if tiny else 1023.0)) + (1.0 if big else 0.0)
    f = m - 1.0
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * fma(w, fma(w, LG6, LG4), LG2)
    t2 = z * fma(w, fma(w, fma(w, LG7, LG5), LG3), LG1)
    r = t2 + t1
    hfsq = 0.5 * f * f
    return k * LN2_HI - ((hfsq - (s * (hfsq + r) + k * LN2_LO)) - f)


@kernel
def _asin_ratio(t):
    p = t * fma(t, fma(t, fma(t, fma(t, fma(t, PS5, PS4), PS3), PS2), PS1), PS0)
    q = fma(t, fma(t, fma(t, fma(t, QS4, QS3), QS2), QS1), 1.0)
    return p / q


@kernel
def fast_asin(x):
    """arcsin(x) for 0 <= x <= 1, ~1 ulp (fdlibm e_asin.c: its branches as selects, sharing one
    evaluation of the rational function R at the argument of the branch taken)."""
    small_x = x < 0.5
    # |x| < 0.5: asin = x + x R(x^2); 0.5 <= x <= 1: asin = pi/2 - 2 asin(sqrt((1 - x)/2))
    t = x * x if small_x else (1.0 - x) * 0.5
    r = _asin_ratio(t)
    small = x + x * r
    s = np.sqrt(t)
    near_one = PIO2_HI - (2.0 * (s + s * r) - PIO2_LO)
    w = np.uint64(np.float64(s).view(np.uint64) & HIGH_WORD_MASK).view(np.float64)
    c = (t - w * w) / max(s + w, 1e-300)  # x = 1 takes the near_one branch
    pp = 2.0 * s * r - (PIO2_LO - 2.0 * c)
    qq = PIO4_HI - 2.0 * w
    middle = PIO4_HI - (pp - qq)
    large = near_one if x >= 0.975 else middle
    return small if small_x else large


@kernel
def fast_asin_below_half(x):
    """:func:`fast_asin` for 0 <= x < 0.5 only: its first branch alone, the same value there,
    without the square root and the division of the other branches (for a loop whose lanes
    are known to lie below 0.5)."""
    return x + x * _asin_ratio(x * x)


@kernel
def _cos_sin_kernels(y0, y1):
    """(cos, sin) of y0 + y1, |y0 + y1| <= pi/4 (FreeBSD k_cos.c, k_sin.c with a tail y1)."""
    z = y0 * y0
    w = z * z
    rc = z * fma(z, fma(z, C3, C2), C1) + w * w * fma(z, fma(z, C6, C5), C4)
    hz = 0.5 * z
    one_minus = 1.0 - hz
    cos_value = one_minus + (((1.0 - one_minus) - hz) + (z * rc - y0 * y1))
    rs = fma(z, fma(z, S4, S3), S2) + z * w * fma(z, S6, S5)
    v = z * y0
    sin_value = y0 - ((z * (0.5 * y1 - v * rs) - y1) - v * S1)
    return cos_value, sin_value


@kernel
def fast_cos(x):
    """cos(x) for |x| <= COS_LIMIT, ~1 ulp: x = n pi/2 + y (three-part reduction), then the
    kernel of the quadrant n mod 4, selected without branches."""
    fn = (x * INV_PIO2 + ROUND_SHIFTER) - ROUND_SHIFTER  # round to nearest
    r = x - fn * PIO2_1
    t = r
    w = fn * PIO2_2
    r = t - w
    w = fn * PIO2_2T - ((t - r) - w)
    t = r
    w = fn * PIO2_3
    r = t - w
    w = fn * PIO2_3T - ((t - r) - w)
    y0 = r - w
    y1 = (r - y0) - w
    c, sn = _cos_sin_kernels(y0, y1)
    quadrant = fn - 4.0 * np.floor(fn * 0.25)  # n mod 4, exactly
    value = c if quadrant == 0.0 else (-sn if quadrant == 1.0 else (-c if quadrant == 2.0 else sn))
    return value


#: |x| up to which fast_cos's reduction by pi/2 takes n = 0 (x 2/pi <= 0.4966 < 1/2) and leaves
#: x itself, with a zero tail: :func:`fast_cos_small` holds there.
SMALL_ANGLE = 0.78


@kernel
def fast_cos_small(x):
    """:func:`fast_cos` for |x| <= :data:`SMALL_ANGLE`, the same value: there its reduction gives
    n = 0, y0 = x and y1 = +0 exactly, and the quadrant's select takes the cosine kernel, so
    this is that kernel alone (without the reduction, the sine kernel and the select)."""
    return _cos_sin_kernels(x, 0.0)[0]


@kernel
def _in_cos_domain(a, b):
    """Both arguments within :data:`COS_LIMIT` (False for NaN)."""
    return abs(a) <= COS_LIMIT and abs(b) <= COS_LIMIT


@kernel
def cos_product(a, b):
    """cos(a) cos(b), through :func:`fast_cos` where both are within its domain, else libm
    (a compiled select: for vectorised callers use :func:`cos_product_lanes`)."""
    if _in_cos_domain(a, b):
        return fast_cos(a) * fast_cos(b)
    return math.cos(a) * math.cos(b)


@kernel
def cos_product_lanes(a, b, out, lo, hi):
    """out[i] = cos(a[i]) cos(b[i]) for lo <= i < hi: one vectorised pass of :func:`fast_cos`,
    then libm for the (rare) lanes beyond :data:`COS_LIMIT` or not finite, so every lane gets
    the value of :func:`cos_product`. Where every angle of the range is within
    :data:`SMALL_ANGLE`, by :func:`fast_cos_small` (the same values)."""
    within = True
    for i in range(lo, hi):
        within = within & (abs(a[i]) <= SMALL_ANGLE) & (abs(b[i]) <= SMALL_ANGLE)  # (False for NaN)
    if within:  # (roll and pitch of a drone in flight: nearly always)
        for i in range(lo, hi):
            out[i] = fast_cos_small(a[i]) * fast_cos_small(b[i])
        return
    for i in range(lo, hi):
        out[i] = fast_cos(a[i]) * fast_cos(b[i])
    for i in range(lo, hi):
        if not _in_cos_domain(a[i], b[i]):
            out[i] = cos_product(a[i], b[i])


@numba.njit(cache=True, error_model="numpy")
def _map(kind, x, out):
    for i in range(x.size):
        if kind == 0:
            out[i] = fast_exp(x[i])
        elif kind == 1:
            out[i] = fast_log(x[i])
        elif kind == 2:
            out[i] = fast_asin(x[i])
        else:
            out[i] = cos_product(x[i], 0.0)


def apply(name: str, x) -> np.ndarray:
    """Elementwise ``fast_exp``/``fast_log``/``fast_asin``/``fast_cos`` on an array (for tests;
    "cos" is :func:`cos_product` with b = 0, libm beyond :data:`COS_LIMIT`)."""
    a = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty_like(a)
    _map({"exp": 0, "log": 1, "asin": 2, "cos": 3}[name], a.reshape(-1), out.reshape(-1))
    return out
