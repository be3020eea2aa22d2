"""hb-fig7's failure-ratio table on variants whose gamma grids differ (the coarse grids
below full size): one row per gamma of their union, NaN where a variant did not run."""

from __future__ import annotations

import numpy as np

from reachkit.experiments.hersch_billard.hb_fig7 import VARIANT_LABELS, HBFig7


def test_table_aligns_variants_on_the_union_of_their_gammas():
    result = {
        "run_variant": np.array(["joint", "m", "cm", "cm", "authors", "cm"]),
        "run_gamma": np.array([0.0, 0.1, 0.05, 0.1, 0.1, 0.1]),
        "run_decay": np.array([1.0, 1.0, 1.0, 1.0, 1.0, 0.995]),
        "failure_ratio": np.array([0.0, 0.3, 0.1, 0.2, 0.4, 0.0]),
    }
    (table,) = HBFig7().tables(result).values()
    np.testing.assert_array_equal(table["gamma"], [0.0, 0.05, 0.1])
    expected = {"m": [0.0, np.nan, 0.3], "cm": [0.0, 0.1, 0.2], "authors": [0.0, np.nan, 0.4]}
    for variant, column in expected.items():
        np.testing.assert_array_equal(table[f"failure ratio, {VARIANT_LABELS[variant]}"], column)
