"""PNG figures of a run (report Figs. 2-13) and of its terrain."""
