# atpid's sweeper: every point checked before any work, then computed in chunks (pipelines.sweep).
_target_: hydra_plugins.atpid_sweeper.AtpidSweeper
params: null
