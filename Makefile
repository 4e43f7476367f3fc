# Set-up on a fresh clone: `make run` or `make test` create .venv and install on first use.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: run demo test test-all slurm-check benchmark lint clean paper design-map predictor wheel-check docs audit

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --progress-bar off --upgrade pip
	@# pip says nothing while it unpacks the wheels (~25 s on a fresh machine): a line every 5 s meanwhile
	@# setuptools' notice on every editable install with a package-dir (conf/ -> pipelines.conf) says
	@# nothing about this project: silenced by its message
	PYTHONWARNINGS="ignore:Editable installation" $(PY) -m pip install --progress-bar off -e '.[dev]' & pid=$$!; \
		while kill -0 $$pid 2>/dev/null; do sleep 5; kill -0 $$pid 2>/dev/null && echo "  ... pip is still installing"; done; \
		wait $$pid
	touch $(STAMP)

# The main job: a small real sweep over the three grain masses (model-based PCA and closed loop).
run: $(STAMP)
	$(PY) -m pipelines.sweep grain_mass=0.1,0.2,0.3 name=quickstart -m
	@echo
	@echo "Results: data/sweeps/quickstart/results.parquet"
	@echo "Open them with:  $(PY) -c \"import pandas as pd; print(pd.read_parquet('data/sweeps/quickstart/results.parquet'))\""
	$(PY) -m pipelines.report data/sweeps/quickstart
	@echo "Figures and summary: reports/quickstart/ (its figures, summary.md)"

demo: $(STAMP)
	$(PY) -m pipelines.tools.demo

# the suite on both cores (pytest-xdist): 5 min 43 s against 12 min 52 s in one process, this machine;
# the fault tier (marker faults: full disks, signals, corrupt files, killed workers) after the rest
# (measured: 4 min 37 s + 2 min 40 s = 7 min 47 s, where the one-tier suite before took 8 min 12 s
# on the same afternoon)
test: $(STAMP)
	$(PY) -m pytest -q -n 2 -m 'not slow and not slurm and not docs and not faults'
	@echo "the fault tier:"
	$(PY) -m pytest -q -n 2 -m faults

test-all: $(STAMP)
	$(PY) -m pytest -q -n 2 -m 'not slurm'

# The cluster path on a real scheduler: a single-node SLURM cluster on this host (Debian's
# slurm-wlm and munge, installed when missing; config, state and logs under SLURM_DIR), the
# tests/slurm tier against it, and the daemons stopped whatever the outcome (~6 min).
SLURM_DIR ?= /tmp/atpid-slurm
slurm-check: $(STAMP)
	tests/slurm/cluster.sh start $(SLURM_DIR)
	SLURM_CONF=$(SLURM_DIR)/slurm.conf ATPID_REAL_SLURM=1 $(PY) -m pytest -q -m slurm tests/slurm; \
		rc=$$?; tests/slurm/cluster.sh stop $(SLURM_DIR); exit $$rc

benchmark: $(STAMP)
	$(PY) -m pipelines.benchmark

# The documentation site (mkdocs, material theme, the API reference from the docstrings) into
# build/site/; --strict: a broken link or reference fails the build. Its own extra, installed once.
# Then the docs' code blocks run (tests/test_docs.py, marker docs; about 2 min on two cores).
DOCS_STAMP := $(VENV)/.docs-installed
$(DOCS_STAMP): $(STAMP) pyproject.toml
	PYTHONWARNINGS="ignore:Editable installation" $(PY) -m pip install --progress-bar off -q -e '.[docs]'
	touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --quiet
	@echo "docs: build/site/index.html; now every code block of the tutorial and the how-to pages, at small size"
	$(PY) -m pytest -q -n 2 -m docs tests/test_docs.py

lint: $(STAMP)
	$(PY) -m ruff check .

# The reliability audit (README: Reliability): every round-4 case as a real command in a fresh
# folder, about 3 minutes; exits 1 unless every case is answered clearly.
audit: $(STAMP)
	$(PY) tests/audit/round4.py

clean:
	rm -rf $(VENV) .pytest_cache

# The paper's studies at full size -> reports/paper/ (one process: every study, the single-run figures, the report).
paper: $(STAMP)
	$(PY) -m pipelines.studies.paper --out reports/paper

# Beyond the paper: the design map (2,560 decisions over A, mu, g; ~1 min on two cores), a
# predictor fitted on a dense scan of every node (data/sweeps/design_map/predictor.npz; ~12 min
# on two cores when the code has changed, the labels are cached per code) and judged on 200
# held-out points labelled alike (~1.5 min), and the paper's report with the map's figures.
# The map's rows are made anew (a change of the code that changes the points' keys would
# otherwise leave the old code's rows beside the new ones); its cached labels are kept.
design-map: $(STAMP)
	find data/sweeps/design_map -mindepth 1 -maxdepth 1 ! -name map_labels.parquet ! -name heldout.parquet \
		-exec rm -rf {} + 2>/dev/null || true
	$(PY) -m pipelines.sweep +experiment=design_map -m
	$(PY) -m pipelines.studies.train_predictor data/sweeps/design_map --labels dense
	$(PY) -m pipelines.studies.paper --out reports/paper --design-map

# Ship the map's predictor as atpid's own (atpid/learned/predictors/paper.npz), then the report again:
# the learned-start studies are keyed on the shipped file and rerun.
# The learned-start study's rows of the file before are cleared (keyed on the file, they would
# stay beside the new ones). Commit the new file before the report for clean revisions.
predictor: design-map
	cp data/sweeps/design_map/predictor.npz atpid/learned/predictors/paper.npz
	rm -rf data/sweeps/schedule_learned
	$(PY) -m pipelines.studies.paper --out reports/paper --design-map

# The installed package outside the checkout: build the wheel, install it into a fresh venv, run
# the main sweep and its report from an empty folder (CI runs this after the tests).
WHEEL_TMP := $(shell mktemp -d -u /tmp/atpid-wheel.XXXXXX)
wheel-check: $(STAMP)
	rm -rf dist && $(PY) -m build --wheel --outdir dist . && rm -rf build
	$(PYTHON) -m venv $(WHEEL_TMP)/venv
	$(WHEEL_TMP)/venv/bin/pip install --progress-bar off dist/*.whl
	cd $(WHEEL_TMP) && ./venv/bin/atpid-sweep grain_mass=0.1,0.2,0.3 name=wheel pca.cm_duration=2 control.duration=3 -m
	cd $(WHEEL_TMP) && ./venv/bin/atpid-report data/sweeps/wheel
	test -f $(WHEEL_TMP)/data/sweeps/wheel/results.parquet && test -f $(WHEEL_TMP)/reports/wheel/summary.md
	$(WHEEL_TMP)/venv/bin/python -c "import pandas as pd; t = pd.read_parquet('$(WHEEL_TMP)/data/sweeps/wheel/results.parquet'); \
		assert len(t) == 3 and (t.status == 'ok').all() and t.source_hash.nunique() == 1, t; print(t[['grain_mass', 'h_opt', 'source_hash']])"
	cd $(WHEEL_TMP) && ./venv/bin/python -c "import atpid; h = atpid.predict_optimal_height(atpid.Plant(grain_mass=0.1), 0.02); \
		assert 0.3 < h < 0.5, h; print('shipped predictor:', h, 'm')"
	rm -rf $(WHEEL_TMP) dist
	@echo "wheel-check: the installed package ran a sweep and its report from an empty folder"
