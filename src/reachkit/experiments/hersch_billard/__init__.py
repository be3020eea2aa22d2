"""Experiments of Hersch & Billard 2008, multi-referential reaching: one module per
figure or table (hb-vite, hb-table1, hb-fig7, hb-fig10-12, hb-fig13, hb-fig15,
hb-fig16).

The seed leaves the length unit of its Cartesian weights unsaid (W_x^-1 = I, and
gamma in rad^2 per length unit squared, section 3.6). `SEED_LENGTH_UNIT` is the one
every experiment uses unless it compares units: centimetres, the unit under which
hb-fig7 finds the seed's onset of spurious attractors (Fig. 7) and hb-table1 its
limits hit without avoidance; hb-fig7, hb-table1 and hb-fig13 also run metres and
report what changes.
"""

#: [m] The length in which W_x^-1 = I and gamma are expressed in the experiments.
SEED_LENGTH_UNIT = 0.01
