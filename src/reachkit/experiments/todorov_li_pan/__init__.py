"""Experiments of Todorov, Li & Pan 2005, hierarchical control of redundant
manipulators: one module per figure (tlp-fig2, tlp-fig3, ...)."""
