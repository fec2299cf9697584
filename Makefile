# `make demo` and `make test` set everything up on a fresh machine (a venv in .venv).
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test install clean

$(STAMP): pyproject.toml constraints.txt
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[train,test]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/riotlog demo

test: $(STAMP)
	$(PY) -m pytest -n auto

clean:
	rm -rf $(VENV) riotlog-demo .pytest_cache
