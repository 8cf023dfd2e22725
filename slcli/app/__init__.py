"""Entry layer: the console script, the Hydra app, the run / report / bench commands."""
