# mk/python.mk — the Python binding (bindings/python, ctypes over libspsw.so).
# Nothing to compile: the package loads $(BUILD)/lib/libspsw.so.0 (and the
# optional libspsw-gl / libspsw-net) at import time.  `make test` runs its
# pytest suite through the `pytest` hook; it is skipped, with a message,
# when $(PYTHON) lacks numpy or pytest (scripts/setup.sh installs both).

HAVE_PY_NUMPY ?= $(shell $(PYTHON) -c "import numpy, pytest" >/dev/null 2>&1 && echo 1 || echo 0)

RUN_TEST_HOOKS += pytest

PYTEST_DEPS := $(BUILD)/lib/libspsw.so $(wildcard $(BUILD)/bin/spsw-render)

.PHONY: pytest
ifeq ($(HAVE_PY_NUMPY),1)
pytest: $(PYTEST_DEPS)
	@echo "== pytest bindings/python/tests (library from $(BUILD)/lib)"
	SPSW_LIBRARY_PATH=$(CURDIR)/$(BUILD)/lib SPSW_BIN_DIR=$(CURDIR)/$(BUILD)/bin \
	  SPSW_DATA_DIR=$(CURDIR)/tests/data PYTHONDONTWRITEBYTECODE=1 \
	  timeout 900 $(PYTHON) -m pytest -q -rs -p no:cacheprovider bindings/python/tests
else
pytest:
	@echo "SPSW-SKIPPED-RUNNER: pytest bindings/python/tests: $(PYTHON) lacks numpy or pytest (run: $(PYTHON) -m pip install numpy pytest)"; case "$$CI" in true|1) exit 1;; esac
endif

# A platform wheel with libspsw (and the GL / net layers where their
# dependencies exist) compiled and bundled: $(BUILD)/wheel/spsw-*.whl.
.PHONY: wheel
wheel:
	$(PYTHON) -m pip wheel --no-deps -w $(BUILD)/wheel bindings/python
