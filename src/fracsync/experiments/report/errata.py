"""The known errata of the paper and what fracsync does instead (the report's last section)."""

from __future__ import annotations

__all__ = ["ERRATA", "errata_section"]


ERRATA = (
    (
        "Eq. (32)",
        "drops a sign: the minimiser of (30) is dU = -(G^T Q G + R)^-1 G^T Q E_free "
        "(used); the printed sign increases the cost.",
    ),
    (
        "Remark 2 / eq. (35)",
        "bounds u_p from above only; the stability proof (43) needs "
        "|u_p| <= Max_up, so u_p is saturated on both sides.",
    ),
    (
        "Eq. (27)",
        "the last row of G repeats g_{Np-1}; G is lower-triangular Toeplitz, G[k, j] = g_{k-j}.",
    ),
    (
        "Eqs. (11)-(12)",
        "keep only the antecedent factor at x_bar; the exact sup-product of a "
        "Gaussian input and a Gaussian MF is exp(-(x-m)^2 / (2 (sigma_x^2 + sigma^2))) (default, "
        "fuzzification='exact'; 'paper' reproduces the print, with lower/upper kept in order).",
    ),
    (
        "Eq. (12) recurrence",
        "mu(t) = lambda mu(t-1) + g(t) is bounded only by 1/(1-lambda); "
        "the default is the convex form (1-lambda) g(t) + lambda mu(t-1) "
        "('paper' keeps the print).",
    ),
    (
        "Eqs. (15)-(17)",
        "give a regressor that sums to 1/2; standard Nie-Tan (sums to 1) is "
        "used: it only rescales theta.",
    ),
    ("Example 1 centres", "printed m = [10, 0, 10] has lost a minus sign: [-10, 0, 10]."),
    (
        "Table 1 vs Table 2",
        "Table 2's sqrt(sum e^2) is not consistent with Table 1's MSE over "
        "10^4 samples (it matches about 10^3); both metrics are reported, each named.",
    ),
    (
        "Table 1, sliding mode",
        "2500 / 1900 cannot be mean square errors of a synchronizing "
        "controller of this system (the uncontrolled error is of order 10^1-10^2); our "
        "reconstruction of Lin & Lee (2011) is reported beside them.",
    ),
)


def errata_section() -> list[str]:
    """Markdown lines of the errata section."""
    lines = ["## Known errata of the paper and what fracsync does", ""]
    return lines + [f"- **{where}**: {what}" for where, what in ERRATA]
