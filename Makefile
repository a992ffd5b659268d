# Gridshell Webs: environments, packaging and tests.
#
#   make demo      the three example webs, slats, reports and a render in demo/out/
#   make test      set everything up, build the zip, run the solver and Blender suites
#   make test-solver / make test-blender   one suite (after make test set things up)
#   make test-blender42 / make test-blender53   the Blender suite under one bpy
#   make venv      the solver's .venv (NumPy 1.24, SciPy 1.15.3, pytest)
#   make venv-bpy42 / make venv-bpy53   the bpy 4.2 / 5.3 test venvs (Blender's NumPy)
#   make sysdeps   the system libraries bpy needs (apt-get, when run as root)
#   make extension dist/gridshell_webs-<version>-linux-x64.zip (what the tests install)
#   make release   one zip per platform (linux-x64, windows-x64, macos-arm64, macos-x64)
#   make wheels    fetch the bundled SciPy wheels (linux-x64 cp311 + cp313)
#   make clean     remove built zips and caches (keeps venvs and wheels)
#   make distclean also remove the venvs and wheels
#
# Every setup step is idempotent: a stamp file records a finished environment, so
# a second `make test` only runs the tests. Stamp names carry the pins, so
# changing a pin below rebuilds that environment.

SHELL := /bin/bash
# -e: stop a recipe at its first failing command; pipefail: a failing pipe stage counts.
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help
MAKEFLAGS += --no-print-directory

# --- pins -------------------------------------------------------------------
# SciPy 1.15.3 is the one release that runs on Blender 4.2 (NumPy 1.24.3,
# Python 3.11) and on 5.1+ (NumPy 2.3, Python 3.13); 1.16 needs NumPy >= 1.25.2.
SCIPY_VERSION := 1.15.3
THREADPOOLCTL_VERSION := 3.6.0
PYTEST_VERSION := 9.2.0
# The NumPy that each Blender release bundles (Blender's versions.cmake).
# bpy 4.2 has no NumPy pin and bpy 5.3 would take NumPy 2.5 (which breaks
# SciPy 1.15's numpy<2.5), so the test venvs pin it themselves.
NUMPY_42 := 1.24.3
NUMPY_53 := 2.3.4
# Oldest supported Blender (4.2 LTS, newest 4.2.x bugfix) and the newest one.
BPY_42 := 4.2.*
BPY_53 := 5.3.0

PYTHON311 ?= python3.11
# pyenv's python3.13 shim only works where 3.13 is an active pyenv version, so
# the recipe also looks in $(PYENV_ROOT)/versions directly.
PYTHON313 ?= python3.13
PYENV_ROOT ?= $(HOME)/.pyenv

PIP_FLAGS := --disable-pip-version-check --progress-bar off
BPY42_PY := .venv-bpy42/bin/python

# --- derived paths ----------------------------------------------------------
EXT_ID := gridshell_webs
VERSION := $(shell sed -n 's/^version *= *"\([^"]*\)".*/\1/p' blender_manifest.toml)
ZIP := dist/$(EXT_ID)-$(VERSION)-linux-x64.zip
RELEASE_PLATFORMS := linux-x64 windows-x64 macos-arm64 macos-x64

VENV_STAMP := .venv/.stamp-py311-numpy$(NUMPY_42)-scipy$(SCIPY_VERSION)-tpc$(THREADPOOLCTL_VERSION)-pytest$(PYTEST_VERSION)
BPY42_STAMP := .venv-bpy42/.stamp-py311-bpy$(subst *,x,$(BPY_42))-numpy$(NUMPY_42)-pytest$(PYTEST_VERSION)
BPY53_STAMP := .venv-bpy53/.stamp-py313-bpy$(BPY_53)-numpy$(NUMPY_53)-pytest$(PYTEST_VERSION)

# Blender's extension command line ships inside the bpy wheel and uses only the
# stdlib, so it builds and validates zips without a Blender binary. Recursive
# (=) variables: the wildcard is evaluated when a recipe runs, i.e. after the
# bpy venv exists.
BLENDER_EXT = $(firstword $(wildcard .venv-bpy42/lib/python3.11/site-packages/bpy/4.*/scripts/addons_core/bl_pkg/cli/blender_ext.py))
# The tag list the manifest is checked against (the CLI checks no tags without it).
BLENDER_TAGS = $(abspath $(dir $(BLENDER_EXT))../../../modules/_bpy_internal/extensions/tags.py)

# Libraries that bpy/__init__.so links against, plus Mesa EGL for Workbench renders.
SYSDEPS := libx11-6 libxrender1 libxfixes3 libxi6 libxkbcommon0 libxext6 libsm6 \
           libice6 libgl1 libegl1 libegl-mesa0 libgl1-mesa-dri

.PHONY: help sysdeps venv venv-bpy42 venv-bpy53 wheels extension release \
        test test-solver test-blender test-blender42 test-blender53 demo clean distclean

help:
	@sed -n '3,14s/^# \{0,1\}//p' Makefile

# --- system libraries -------------------------------------------------------
# Checked every time (dpkg-query is instant); apt-get update runs only when
# something is missing. Without root or apt we only say what is missing: bpy's
# import will then fail with the library's name.
sysdeps:
	@if ! command -v dpkg-query >/dev/null; then \
	  echo "sysdeps: no dpkg here; make sure these libraries (Debian names) exist: $(SYSDEPS)"; exit 0; fi; \
	missing=""; for p in $(SYSDEPS); do \
	  dpkg-query -W -f='$${Status}' "$$p" 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; done; \
	if [ -z "$$missing" ]; then exit 0; fi; \
	if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  echo "sysdeps: installing$$missing"; \
	  export DEBIAN_FRONTEND=noninteractive; \
	  apt-get update -qq && apt-get install -y -qq --no-install-recommends $$missing; \
	else \
	  echo "sysdeps: MISSING system libraries for bpy:$$missing"; \
	  echo "sysdeps: install them as root: apt-get install$$missing"; \
	fi

# --- Python environments ----------------------------------------------------
# .venv: the solver's own environment (python -m solver, tests/solver).
venv: $(VENV_STAMP)
$(VENV_STAMP):
	@.venv/bin/python -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null \
	  || { rm -rf .venv; $(PYTHON311) -m venv .venv; }
	.venv/bin/pip install $(PIP_FLAGS) numpy==$(NUMPY_42) scipy==$(SCIPY_VERSION) threadpoolctl==$(THREADPOOLCTL_VERSION) pytest==$(PYTEST_VERSION)
	@rm -f .venv/.stamp-*; touch $@

# The bpy venvs deliberately have no SciPy: the add-on must get it from the
# wheels bundled in the zip, exactly as in a real Blender.
venv-bpy42: $(BPY42_STAMP)
$(BPY42_STAMP): | sysdeps
	@.venv-bpy42/bin/python -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null \
	  || { rm -rf .venv-bpy42; $(PYTHON311) -m venv .venv-bpy42; }
	.venv-bpy42/bin/pip install $(PIP_FLAGS) "bpy==$(BPY_42)" numpy==$(NUMPY_42) pytest==$(PYTEST_VERSION)
	@$(call assert_no_scipy,.venv-bpy42)
	@rm -f .venv-bpy42/.stamp-*; touch $@

venv-bpy53: $(BPY53_STAMP)
$(BPY53_STAMP): | sysdeps
	@py=""; for c in $(PYTHON313) $$(ls -d $(PYENV_ROOT)/versions/3.13*/bin/python3.13 2>/dev/null | sort -V -r); do \
	  if "$$c" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 13))' 2>/dev/null; then py="$$c"; break; fi; done; \
	if [ -z "$$py" ]; then \
	  echo "ERROR: Python 3.13 not found (tried '$(PYTHON313)' and $(PYENV_ROOT)/versions/3.13*)." >&2; \
	  echo "       Blender 5.1+ (bpy $(BPY_53)) exists only for CPython 3.13: 'pyenv install 3.13'," >&2; \
	  echo "       or run 'make PYTHON313=/path/to/python3.13 ...'." >&2; exit 1; fi; \
	.venv-bpy53/bin/python -c 'import sys; sys.exit(sys.version_info[:2] != (3, 13))' 2>/dev/null \
	  || { rm -rf .venv-bpy53; echo "$$py -m venv .venv-bpy53"; "$$py" -m venv .venv-bpy53; }
	.venv-bpy53/bin/pip install $(PIP_FLAGS) bpy==$(BPY_53) numpy==$(NUMPY_53) pytest==$(PYTEST_VERSION)
	@$(call assert_no_scipy,.venv-bpy53)
	@rm -f .venv-bpy53/.stamp-*; touch $@

# A SciPy in a bpy venv would shadow the bundled wheel and hide packaging bugs.
define assert_no_scipy
if $(1)/bin/python -c 'import importlib.util, sys; sys.exit(importlib.util.find_spec("scipy") is None)'; then \
  echo "ERROR: $(1) has SciPy installed; the Blender tests must use the bundled wheel. Run: $(1)/bin/pip uninstall -y scipy" >&2; exit 1; fi
endef

# --- bundled wheels ---------------------------------------------------------
# Instant when the wheels are already in wheels/ (no network). Also rewrites the
# manifest's `wheels = [...]` to what is present. FETCH_WHEELS_ARGS=--all for all
# release platforms.
wheels:
	$(PYTHON311) tools/fetch_wheels.py $(FETCH_WHEELS_ARGS)

# --- packages ---------------------------------------------------------------
# The linux-x64 zip the tests install. Built with --split-platforms even for one
# platform: that packs only the wheels for linux-x64 (wheels/ may also hold the
# other platforms' after `make release`) and stamps `platforms = ["linux-x64"]`
# into the zip's manifest. The CLI writes every manifest platform and names them
# <id>-<version>-linux_x64.zip, so it builds into a scratch folder and we keep,
# renamed, only the linux one. `validate .` first checks the source manifest and
# its tags (the CLI checks no tags unless given --valid-tags).
# What the zips are built from: a copy (hard links) of the extension's own
# top-level entries. Anything else in the checkout's root stays out: the
# web.obj, report.json and cut/ that the README's command-line examples write
# there, a user's .blend files, demo/ and docs/. Inside the copy, Blender's
# builder still applies the manifest's paths_exclude_pattern (__pycache__, ...).
EXT_ENTRIES := blender_manifest.toml __init__.py README.md operators panels solver wheels
STAGE := build/extension-src

define stage_extension
rm -rf $(STAGE); mkdir -p $(STAGE); cp -Rl $(EXT_ENTRIES) $(STAGE)/ 2>/dev/null || { rm -rf $(STAGE); mkdir -p $(STAGE); cp -R $(EXT_ENTRIES) $(STAGE)/; }
endef

extension: venv-bpy42 wheels
	@test -n "$(BLENDER_EXT)" || { echo "ERROR: blender_ext.py not found in .venv-bpy42's bpy" >&2; exit 1; }
	$(BPY42_PY) $(BLENDER_EXT) validate . --valid-tags $(BLENDER_TAGS)
	@$(stage_extension)
	@mkdir -p dist; rm -f $(ZIP); tmp=$$(mktemp -d); trap 'rm -rf "$$tmp"' EXIT; \
	echo "$(BPY42_PY) $(BLENDER_EXT) build --source-dir $(STAGE) --output-dir $$tmp --split-platforms --valid-tags $(BLENDER_TAGS)"; \
	$(BPY42_PY) $(BLENDER_EXT) build --source-dir $(STAGE) --output-dir "$$tmp" --split-platforms --valid-tags $(BLENDER_TAGS); \
	built="$$tmp/$(EXT_ID)-$(VERSION)-linux_x64.zip"; \
	test -f "$$built" || { echo "ERROR: the CLI did not write $$built; it wrote: $$(ls $$tmp)" >&2; exit 1; }; \
	mv "$$built" $(ZIP)
	$(BPY42_PY) $(BLENDER_EXT) validate $(ZIP)
	@echo "extension: $(ZIP) ($$(du -h $(ZIP) | cut -f1))"

# One zip per platform for publishing, each with only its own SciPy wheels.
# The CLI's names use linux_x64; the release names use the manifest's linux-x64.
release: venv-bpy42
	$(PYTHON311) tools/fetch_wheels.py --all
	$(BPY42_PY) $(BLENDER_EXT) validate . --valid-tags $(BLENDER_TAGS)
	@$(stage_extension)
	@mkdir -p dist
	$(BPY42_PY) $(BLENDER_EXT) build --source-dir $(STAGE) --output-dir dist --split-platforms --valid-tags $(BLENDER_TAGS)
	@for p in $(RELEASE_PLATFORMS); do \
	  src=dist/$(EXT_ID)-$(VERSION)-$${p//-/_}.zip; dst=dist/$(EXT_ID)-$(VERSION)-$$p.zip; \
	  test -f "$$src" || { echo "ERROR: $$src was not built" >&2; exit 1; }; \
	  mv -f "$$src" "$$dst"; \
	  n=$$($(BPY42_PY) -c 'import sys, zipfile; print(sum(n.endswith(".whl") for n in zipfile.ZipFile(sys.argv[1]).namelist()))' "$$dst"); \
	  test "$$n" = 3 || { echo "ERROR: $$dst holds $$n wheels, expected 3 (SciPy cp311 and cp313, threadpoolctl)" >&2; exit 1; }; \
	  $(BPY42_PY) $(BLENDER_EXT) validate "$$dst"; \
	  echo "release: $$dst ($$(du -h $$dst | cut -f1))"; \
	done
	@# the tracked manifest lists the linux-x64 wheels (what make extension packs)
	$(PYTHON311) tools/fetch_wheels.py

# --- tests ------------------------------------------------------------------
# `test` prepares everything, then runs all suites even if one fails (make -k),
# and fails if any failed.
test: sysdeps venv venv-bpy42 venv-bpy53 wheels extension
	@$(MAKE) -k test-solver test-blender

# The solver suite is other people's work in progress: a tests/solver without
# test files yet is reported and skipped; once it has tests, "no tests
# collected" (pytest exit 5) is a failure like any other.
test-solver: venv
	@if ! find tests/solver \( -name 'test_*.py' -o -name '*_test.py' \) 2>/dev/null | grep -q .; then \
	  echo "test-solver: SKIPPED: tests/solver has no test files yet"; exit 0; fi; \
	rc=0; .venv/bin/python -m pytest tests/solver $(PYTEST_ARGS) || rc=$$?; \
	if [ $$rc = 5 ]; then echo "test-solver: FAILED: pytest collected no tests" >&2; fi; exit $$rc

test-blender: test-blender42 test-blender53

# Both Blender versions install the same zip (pytest's header names the bpy
# version). Exit 5 (no tests collected) fails.
test-blender42: venv-bpy42
	@$(call run_blender_tests,.venv-bpy42)
test-blender53: venv-bpy53
	@$(call run_blender_tests,.venv-bpy53)

define run_blender_tests
test -f $(ZIP) || { echo "ERROR: $(ZIP) is missing; run make extension" >&2; exit 1; }; \
rc=0; GRIDSHELL_ZIP=$(abspath $(ZIP)) $(1)/bin/python -m pytest tests/blender $(PYTEST_ARGS) || rc=$$?; \
if [ $$rc = 5 ]; then echo "tests/blender ($(1)): FAILED: pytest collected no tests" >&2; exit 1; fi; exit $$rc
endef

# The three example webs, their slats, OBJ + JSON reports, a .blend and a
# Cycles render in demo/out/ (docs/demo.png, the README's picture, is a copy).
demo: sysdeps venv venv-bpy42 wheels extension
	GRIDSHELL_ZIP=$(abspath $(ZIP)) .venv-bpy42/bin/python demo/make_demo.py --out demo/out

clean:
	rm -rf dist build .pytest_cache tests/.pytest_cache
	find . -name __pycache__ -type d -not -path './.venv*' -prune -exec rm -rf {} +

# Also drop the environments and the downloaded wheels (several GB re-download).
distclean: clean
	rm -rf .venv .venv-bpy42 .venv-bpy53 wheels
