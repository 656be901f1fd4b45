"""Printed reference values of the thesis (Yang 1990), kept once, with their source.

Every value is transcribed from ``thesis.txt`` with the number of decimals
printed; ``DECIMALS`` sets the comparison tolerance (half a unit in the last
printed place).  Where the OCR text is visibly damaged the corrected value is
used and the correction is recorded in ``ERRATA``.  Complex entries are Python
complex literals.  Modal matrices are given by the first column of each
conjugate pair (the second is its conjugate, which the code checks
structurally); ``NORMALISING_ROW`` names, per column, the entry printed as
exactly ``1.0000`` (MATLAB's normalisation), which fixes the column scaling.
"""

from __future__ import annotations

DECIMALS = 4

# ---------------------------------------------------------------- Example 1, part 1
EX1_OMEGA = (2.8284, 4.0000)                      # natural frequencies, after Eq 131
EX1_MODE_SHAPES = ((1.0, 1.0), (1.0, -1.0))       # {w}_1, {w}_2
EX1_LAMBDA = (-1.4142 + 1.4142j, -1.4142 - 1.4142j, -1.1892 + 1.1892j, -1.1892 - 1.1892j,
              1.4142 + 1.4142j, 1.4142 - 1.4142j, 1.1892 + 1.1892j, 1.1892 - 1.1892j)
EX1_LAMBDA_SQ = (0.0 + 4.0j, 0.0 - 4.0j, 0.0 + 2.8284j, 0.0 - 2.8284j)
# Modal matrix (after Eq 136): columns 1 (lambda_5, mode 2) and 3 (lambda_7, mode 1).
EX1_MODAL = {
    "lambda_5": (1.0, -1.0, 0.3536 - 0.3536j, -0.3536 + 0.3536j, -0.2500j, 0.2500j,
                 -0.0884 - 0.0884j, 0.0884 + 0.0884j),
    "lambda_7": (1.0, 1.0, 0.4204 - 0.4204j, 0.4204 - 0.4204j, -0.3536j, -0.3536j,
                 -0.1487 - 0.1487j, -0.1487 - 0.1487j),
}
EX1_NORMALISING_ROW = {"lambda_5": 0, "lambda_7": 0}
EX1_PHI = ((0, 0, 0, 1), (1.3017, -3.3889, 4.3784, 0.1716), (0, 1, 0, 0),
           (4.3784, -22.9693, 44.6249, -38.3410))                         # after Eq 139

# ---------------------------------------------------------------- Example 1, part 2
EX1_G = ((0.0149, -0.0298, 0.1412, 0.0002), (0, 0, 0, 0))                 # after Eq 145
EX1_CL_LAMBDA = (-1.4018 + 1.4267j, -1.4018 - 1.4267j, -1.1745 + 1.2041j, -1.1745 - 1.2041j,
                 1.4018 + 1.4267j, 1.4018 - 1.4267j, 1.1745 + 1.2041j, 1.1745 - 1.2041j)
EX1_CL_LAMBDA_SQ = (-0.0706 + 4.0000j, -0.0706 - 4.0000j, -0.0706 + 2.8284j,
                    -0.0706 - 2.8284j)                                   # Eq 150
EX1_CL_MODAL = {
    "lambda_5": (1.0, -0.9817 + 0.1387j, 0.3504 - 0.3566j, -0.2945 + 0.3987j,
                 -0.0044 - 0.2499j, 0.0390 + 0.2447j, -0.0907 - 0.0860j, 0.1009 + 0.0718j),
    "lambda_7": (1.0, 0.9890 + 0.0986j, 0.4151 - 0.4256j, 0.4525 - 0.3800j,
                 -0.0088 - 0.3533j, 0.0261 - 0.3503j, -0.1540 - 0.1429j, -0.1382 - 0.1565j),
}
EX1_CL_NORMALISING_ROW = {"lambda_5": 0, "lambda_7": 0}
EX1_CL_PHI = ((0, 0, 0, 1), (1.2696, -3.2370, 4.2724, 0.1719), (0, 1, 0, 0),
              (4.2675, -22.1595, 42.8966, -37.4050))                      # after Eq 150
EX1_G_STAR = ((-0.0371, 0.2337, -0.1198, 0.0034), (0, 0, 0, 0))           # after Eq 152

# ---------------------------------------------------------------- Example 1, part 3
EX1V_PHI_A = ((-1.4128 - 1.3219j, 1.1894 + 1.1979j), (1.4141 + 1.4206j, 1.1888 + 1.1277j))
EX1V_PHI_V = ((-0.3274 + 0.3531j, 0.4174 - 0.4204j), (0.3520 - 0.3536j, 0.3928 - 0.4200j))
EX1V_PHI_D = ((0.0883 + 0.0811j, -0.1486 - 0.1454j), (-0.0884 - 0.0872j, -0.1484 - 0.1368j))
EX1V_C_STAR = ((0, 0), (0.0034, 0.0387))                                  # after Eq 156
EX1V_K_STAR = ((6.0000, -2.0000), (-2.0112, 6.1317))
EX1V_LAMBDA_SQ = (-0.0183 + 4.0177j, -0.0183 - 4.0177j, -0.0204 + 2.8495j,
                  -0.0204 - 2.8495j)                                      # Eq 157
EX1V_G = ((0.0066, -0.0048, 0.1076, -0.0029), (0, 0, 0, 0))
EX1V_CL_LAMBDA = (-1.4047 + 1.4301j, -1.4047 - 1.4301j, -1.1781 + 1.2093j, -1.1781 - 1.2093j,
                  1.4047 + 1.4301j, 1.4047 - 1.4301j, 1.1781 + 1.2093j, 1.1781 - 1.2093j)
EX1V_CL_LAMBDA_SQ = (-0.0718 + 4.0177j, -0.0718 - 4.0177j, -0.0745 + 2.8495j,
                     -0.0745 - 2.8495j)                                   # Eq 162
EX1V_CL_MODAL = {
    "lambda_5": (-0.9636 - 0.0726j, 1.0, -0.3627 + 0.3176j, 0.3496 - 0.3559j,
                 -0.0138 + 0.2401j, -0.0044 - 0.2488j, 0.0806 + 0.0888j, -0.0901 - 0.0854j),
    "lambda_7": (1.0, 0.9688 + 0.0431j, 0.4133 - 0.4243j, 0.4187 - 0.3932j,
                 -0.0092 - 0.3507j, 0.0062 - 0.3401j, -0.1526 - 0.1411j, -0.1417 - 0.1432j),
}
EX1V_CL_NORMALISING_ROW = {"lambda_5": 1, "lambda_7": 0}
EX1V_CL_PHI = ((0, 0, 0, 1), (1.2821, -3.2777, 4.2951, 0.1951), (0, 1, 0, 0),
               (4.2822, -22.5219, 43.7790, -38.3175))
EX1V_G_STAR = ((-0.0186, 0.1887, -0.1476, 0.1168), (0, 0, 0, 0))

# ---------------------------------------------------------------- Example 2 (ABE)
EX2_OMEGA = (12.355, 147.24)                 # rad/s, after Eq 164 (3 decimals / 2 decimals)
EX2_OMEGA_DECIMALS = (3, 2)
EX2_G9_FIRST8 = (0.3374, -2.7632, -0.6534, 0.5310, -0.9246, -0.4154, -3.9616, -8.0019)
EX2_CL_POLES = (-0.9725 + 12.355j, -7.1178 + 147.24j, -5.0212 + 381.56j,
                -3.4060 + 638.53j)           # Eq 176 (and Eq 189)
EX2_G_R = (-1.1477, 2.4025, -1.6402, 0.4945, -0.0482, 0.2196, -0.0371, 0.2224)
EX2_G_STAR_RE = (-0.0226, 0.0177, 1.1198, -0.5565, -15.9949, 9.6436, 100.1118, -49.1084)

ERRATA = {
    "EX1_MODAL[lambda_7][3]": "printed 0.4202 - 0.4202i; the mode {1, 1} is symmetric, so "
                              "row 4 equals row 3 (0.4204 - 0.4204i): OCR/typo",
    "EX1_MODAL[lambda_7][7]": "OCR garbled ('-0.1487 - 0.1487i & -0.1487i & -0.1487i'); "
                              "the symmetric mode gives -0.1487 - 0.1487i",
    "EX1_CL_MODAL[lambda_5][7]": "column 1 row 8 printed 0.1099 + 0.0718i but its conjugate "
                                 "column 2 prints 0.1009 - 0.0718i; the computed 0.10095 "
                                 "agrees with column 2: digit transposition in column 1",
    "EX1V_G_STAR": "full-precision G Phi differs from print by up to 4e-4 (-0.1480 vs "
                   "-0.1476); G is printed to 4 decimals and G* = G Phi amplifies that "
                   "rounding by the column sums of |Phi| (up to 48), so the comparison "
                   "tolerance is propagated from the printed digits of G",
}
