"""slcli's Hydra plugins: they must live in the ``hydra_plugins`` namespace to be found."""
