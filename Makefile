# `make demo` and `make test` set everything up on a fresh machine (a venv in .venv).
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
NODE_STAMP := tests/node/node_modules/.installed

.PHONY: demo test install node clean

$(STAMP): pyproject.toml constraints.txt
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[train,cluster,test]'
	touch $(STAMP)

# the viewers' own MCAP reader (@mcap/core) for the tests; skipped where there is no npm
$(NODE_STAMP): tests/node/package.json tests/node/package-lock.json
	@if command -v npm >/dev/null; then \
	  cd tests/node && npm ci --silent --no-audit --no-fund && touch node_modules/.installed; \
	else echo "npm not found: the @mcap/core tests will skip"; fi

install: $(STAMP)

node: $(NODE_STAMP)

demo: $(STAMP)
	$(VENV)/bin/riotlog demo

test: $(STAMP) $(NODE_STAMP)
	$(PY) -m pytest -n auto --durations=15

clean:
	rm -rf $(VENV) riotlog-demo .pytest_cache tests/node/node_modules
