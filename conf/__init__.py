"""atpid's Hydra configs, shipped inside the package as ``pipelines.conf`` (see pyproject.toml),
so that an installed wheel runs the same commands from any folder."""
