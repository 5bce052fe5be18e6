# Quick start: `make run` runs the study's static and dynamic sweeps in small (the shipped
# checkpoints against A* and D* Lite), writes their reports, figures and recordings;
# `make test` runs the test suite.
# Both create .venv (Python >= 3.11) and install the package when it is missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test test-slow lint format bench docs docs-check docs-serve clean mutate

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "mrpp-bench needs Python >= 3.11: run make PYTHON=python3.11")'
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
# torch first, pinned: a looser spec (what the `learn` extra alone asks for) makes pip fetch
# the multi-GB CUDA build, while torch==2.13.0 takes the ~200 MB CPU build on local disk.
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e ".[dev,record,learn,ray,sb3,docs]"
	touch $(STAMP)

QUICK := runs/quick

run: $(STAMP)
	$(BIN)/mrpp-bench sweep experiments/paper_static.toml --size quick --out $(QUICK)/paper_static --resume
	$(BIN)/mrpp-bench sweep experiments/paper_dynamic.toml --size quick --out $(QUICK)/paper_dynamic --resume
	@echo
	@echo "reports:    $(QUICK)/paper_static/report.md  $(QUICK)/paper_dynamic/report.md"
	@echo "figures:    $(QUICK)/paper_static/figures/  $(QUICK)/paper_dynamic/figures/"
	@echo "recordings: $(QUICK)/paper_static/recordings/  $(QUICK)/paper_dynamic/recordings/  (rerun FILE.rrd)"

test: $(STAMP)
	$(BIN)/ruff check mrpp_bench tests benchmarks docs
	$(BIN)/ruff format --check mrpp_bench tests benchmarks docs
	$(BIN)/python -m pytest -m "not slow" --durations=15 --codeblocks tests docs README.md

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow -q

lint: $(STAMP)
	$(BIN)/ruff check mrpp_bench tests benchmarks docs

format: $(STAMP)
	$(BIN)/ruff format mrpp_bench tests benchmarks docs
	$(BIN)/ruff check --fix mrpp_bench tests benchmarks docs

# The documentation site into site/ (--strict: a broken link, anchor, reference or page fails).
docs: $(STAMP)
	DISABLE_MKDOCS_2_WARNING=true NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

# The built site in headless Chromium (Debian's package, installed when missing), failing when
# an image does not load, a navigation link is broken or search finds nothing from file://.
# Screenshots into site-check/ (gitignored); make docs-check UPDATE=1 replaces the committed
# ones in docs/screenshots/.
SCREENSHOTS := $(if $(UPDATE),docs/screenshots,site-check)
docs-check: docs
	command -v chromium >/dev/null || (apt-get update -qq && apt-get install -y -qq chromium)
	$(BIN)/python docs/check_site.py site $(SCREENSHOTS)

docs-serve: $(STAMP)
	DISABLE_MKDOCS_2_WARNING=true NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs serve

# Mutation testing with cosmic-ray: every mutant of MODULE written to disk (numba then
# recompiles the kernels it changes, in a cache of its own), TESTS run against it; the catch
# rate and the survivors are printed. make mutate MODULE=mrpp_bench/baselines/plans.py
# TESTS="tests/experiments/test_movingai.py" (docs/recordings-and-speed.md#mutation-testing).
MODULE ?= mrpp_bench/baselines/plans.py
TESTS ?= tests/experiments/test_movingai.py
MUTATE := .mutate
mutate: $(STAMP)
	$(BIN)/python -m pip install --quiet "cosmic-ray==8.7.*"
	rm -rf $(MUTATE) && mkdir -p $(MUTATE)
	printf '[cosmic-ray]\nmodule-path = "%s"\ntimeout = 300.0\nexcluded-modules = []\ntest-command = "env NUMBA_CACHE_DIR=$(CURDIR)/$(MUTATE)/numba $(CURDIR)/$(BIN)/python -m pytest -x -q -p no:cacheprovider -m \\"not slow\\" %s"\n\n[cosmic-ray.distributor]\nname = "local"\n' "$(MODULE)" "$(TESTS)" > $(MUTATE)/config.toml
	$(BIN)/cosmic-ray init $(MUTATE)/config.toml $(MUTATE)/session.sqlite
	$(BIN)/cosmic-ray baseline $(MUTATE)/config.toml
	$(BIN)/cosmic-ray exec $(MUTATE)/config.toml $(MUTATE)/session.sqlite
	git checkout -- $(MODULE)
	$(BIN)/cr-report $(MUTATE)/session.sqlite --show-diff --surviving-only | grep -E "^mrpp_bench|^[-+] " || true
	@echo "survived: $$($(BIN)/cr-rate $(MUTATE)/session.sqlite)% of the mutants (above: each one, its line and change); $(MUTATE)/session.sqlite holds every outcome"

bench: $(STAMP)
	$(BIN)/python benchmarks/env_throughput.py

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis site
