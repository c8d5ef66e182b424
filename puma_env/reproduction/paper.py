"""The paper's published results (Mazhari & Kumar, Tables I-III and section IV), once."""

from __future__ import annotations

METHODS = ("untuned", "ga", "sa", "gps", "ga-sa", "ga-gps")
CLAIMED_RANKING = ("ga-gps", "gps", "sa", "ga", "untuned")
"""The order of the methods the paper claims, best first."""

GA_GENERATIONS = 500
"""Generations of the paper's GA (population 60)."""
HYBRID_GA_GENERATIONS = 50
"""GA generations of the paper's hybrids before SA or GPS takes over from the GA's best."""

TABLE2_ITSE = {
    "untuned": (1.7552, 2.4988, 42.8599, 1626.4),
    "ga": (1.6986, 1.0123, 17.5934, 1341.0),
    "sa": (0.4223, 0.8931, 12.3256, 1145.0),
    "gps": (0.2587, 0.4193, 2.7545, 967.0231),
    "ga-sa": (0.3809, 1.0315, 7.8821, 1009.5),
    "ga-gps": (0.1535, 0.2637, 4.1985, 340.6403),
}
"""ITSE per method, columns `SCENARIOS`."""

TABLE3_ISEX = {
    "untuned": (0.6125, 0.6176, 0.7390, 0.7402),
    "ga": (0.7745, 0.7833, 0.2060, 0.2080),
    "sa": (0.4936, 0.4960, 0.1751, 0.2792),
    "gps": (0.5357, 0.5363, 0.3077, 0.3094),
    "ga-sa": (0.5183, 0.5206, 0.4470, 0.4519),
    "ga-gps": (0.2272, 0.2331, 0.2406, 0.2490),
}
TABLE3_ISEY = {
    "untuned": (0.1631, 0.1684, 0.1430, 0.1852),
    "ga": (0.1281, 0.1310, 0.1050, 0.6370),
    "sa": (0.0888, 0.0923, 0.1011, 0.1247),
    "gps": (0.1118, 0.1134, 0.0958, 0.1063),
    "ga-sa": (0.0944, 0.0949, 0.0860, 0.0925),
    "ga-gps": (0.0906, 0.0920, 0.0804, 0.1009),
}

GA_BEST_WITHIN_50 = 0.94233
"""The GA's best fitness 'in less than 50 iterations' (section IV)."""
GA_BEST_FINAL = 0.88731
"""The GA's best fitness after its run (section IV)."""
