"""forgeplus_train: how the learned skills are made (behaviour cloning with DAgger on the
training-only scripted teacher, weight soups, the release head, ``train_all``). Nothing here
runs at evaluation; it sits above the evaluator because validation judges breakage with it."""
from __future__ import annotations
