"""The paper's published numbers, for side-by-side tables (never used to tune anything).

Reference: IFAC PapersOnLine 56-2 (2023) 11778–11783, Table 3 (average partial cross
correlation) and Table 4 (PMR results). Rows are CVs (PSE, JT, SLEV), columns MVs
(CFF, MFO, SFW). Some are wrong and are shown as published: Table 4's step-1 rows repeat
one value across each row, and Table 3's e_3 entries exceed the paper's own 0.01 threshold.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PAPER_TABLE3", "PAPER_TABLE4"]

PAPER_TABLE3 = np.array(
    [
        [0.940, 0.149, 0.940],
        [0.404, -0.424, 0.406],
        [0.026, -0.005, 0.026],
    ]
)

PAPER_TABLE4 = {
    "M(0)": np.array([[1.143, 1.144, 1.144], [0.892, 0.890, 0.888], [1.0, 1.0, 1.0]]),
    "M slope": np.array([[0.968, -0.008, 0.343], [-5.163e-4, -0.042, -0.063], [0.0, 0.0, 0.0]]),
    "dP slope": np.array(
        [[0.159, 1.539e-4, 0.020], [-7.254e-4, -0.003, -2.986e-10], [0.0, 0.0, 0.0]]
    ),
}
