.PHONY: pytest test type lint format check-codestyle

pytest test:
	python -m pytest

type:
	mypy sb3_ma3po scripts

lint:
	ruff check sb3_ma3po tests scripts

format:
	ruff format sb3_ma3po tests scripts
	ruff check --fix sb3_ma3po tests scripts

check-codestyle:
	ruff format --check sb3_ma3po tests scripts
	ruff check sb3_ma3po tests scripts
