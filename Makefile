# The commands a newcomer needs; see README.md.
SHELL := /bin/bash
ENV := source env.sh &&

.PHONY: setup test lint demo clean

setup:            ## install everything (Debian packages, .venv, colcon build, env.sh)
	bash scripts/setup.sh

test: setup       ## the whole pytest suite
	$(ENV) python -m pytest tests

lint: setup
	$(ENV) ruff check src tests scripts

demo: setup       ## the main job: a full rearrangement in the simulated cell
	$(ENV) scripts/ros2run coordinator_node demo $(ARGS)

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log env.sh
