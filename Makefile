# The README's two commands: `make fly` and `make test`. Every target bootstraps .venv on first use.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: fly test model firmware bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

fly: $(STAMP)
	$(BIN)/drone fly --log logs/hover.mcap --replay

test: $(STAMP)
	$(BIN)/python -m pytest -n 2 -q

model: $(STAMP)
	$(BIN)/drone model export

firmware: $(STAMP)
	$(BIN)/drone firmware --out firmware/build

bench: $(STAMP)
	$(BIN)/drone bench --json bench.json

clean:
	rm -rf $(VENV) build *.egg-info firmware/build
