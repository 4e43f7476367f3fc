# Hydra's basic sweeper, with every point's values checked before the first job starts.
_target_: hydra_plugins.atpid_sweeper.ValidatingSweeper
max_batch_size: null
params: null
