# Hydra's basic launcher (the jobs one after another in this process), with every job isolated
# as in local_parallel: a value that cannot be composed gets its own row.
_target_: hydra_plugins.slcli_plugins.launcher.IsolatingBasicLauncher
