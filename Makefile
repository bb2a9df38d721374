# colada: thin targets over the `colada` CLI and pytest. Run `make help` for the list.
SHELL := /bin/bash
VENV ?= .venv
BIN := $(VENV)/bin
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

# Python 3.12: on PATH first (a pyenv shim only counts if it really runs 3.12), then pyenv's versions.
PYTHON312 ?= $(shell for p in python3.12 $$(pyenv root 2>/dev/null)/versions/3.12*/bin/python3.12 $$HOME/.pyenv/versions/3.12*/bin/python3.12; do \
  $$p -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))' >/dev/null 2>&1 && { echo $$p; break; }; done)

.PHONY: help install test demo bench-sim record convert recover push pull bench-data pretrain finetune dagger eval push-skill pull-skill bench-policy bench-skill chat study agent-calibrate viz viz-mcap
POLICY ?= act_lora
help:
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | sed 's/:.*## /\t/'

install: ## create .venv (Python 3.12) and install the locked dependency set
	@if [ -z "$(PYTHON312)" ]; then echo "make install: Python 3.12 not found on PATH or in pyenv's versions. Install it (e.g. 'pyenv install 3.12' or 'uv python install 3.12') or pass PYTHON312=/path/to/python3.12." >&2; exit 1; fi
	@[ -x $(BIN)/python ] || $(PYTHON312) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade "uv>=0.9"
	$(BIN)/uv sync --locked --python $(BIN)/python
	@echo "installed: $$($(BIN)/python --version) in $(VENV); run 'make test' or 'make demo'"

test: ## run the test suite (offline)
	HF_HUB_OFFLINE=1 $(BIN)/python -m pytest -q

demo: ## the main job: see README
	$(BIN)/colada demo

bench-sim: ## scripted-expert success per skill and sim speed
	$(BIN)/colada bench-sim

record: ## record demos: make record SKILL=apply_butter N=5 [DEVICE=scripted|keyboard|spacemouse|gamepad]
	$(BIN)/colada record $(SKILL) -n $(or $(N),5) --device $(or $(DEVICE),scripted)

convert: ## recordings/<skill>/*.mcap -> datasets/<skill>: make convert SKILL=apply_butter
	HF_HUB_OFFLINE=1 $(BIN)/colada convert $(SKILL)

recover: ## rewrite a truncated recording: make recover FILE=recordings/x/episode_000003.mcap
	$(BIN)/colada recover $(FILE)

push: ## push datasets/<skill> to the Hub: make push SKILL=apply_butter REPO=user/name
	$(BIN)/colada push $(SKILL) $(REPO)

pull: ## fetch a dataset from the Hub: make pull REPO=user/name [SKILL=apply_butter]
	$(BIN)/colada pull $(REPO) $(SKILL)

bench-data: ## recording overhead, MCAP MiB/min, conversion speed
	HF_HUB_OFFLINE=1 $(BIN)/python -m pipeline.bench_data

pretrain: ## record, convert and pretrain the base: make pretrain [SKILLS="place_bread push_plate"] [POLICY=act]
	HF_HUB_OFFLINE=1 $(BIN)/colada pretrain --policy $(POLICY) $(if $(SKILLS),--skills "$(SKILLS)")

finetune: ## learn a new skill: make finetune SKILL=apply_butter [POLICY=act]
	HF_HUB_OFFLINE=1 $(BIN)/colada finetune $(SKILL) --policy $(POLICY)

dagger: ## retrain a kitchen skill on its own rollouts, labelled by the scripted expert: make dagger SKILL=place_lettuce [ROUNDS=1]
	HF_HUB_OFFLINE=1 $(BIN)/colada dagger $(SKILL) --rounds $(or $(ROUNDS),1)

eval: ## rollouts with the skill's adapter: make eval SKILL=apply_butter [N=20] [POLICY=act]
	HF_HUB_OFFLINE=1 $(BIN)/colada eval $(SKILL) -n $(or $(N),20) --policy $(POLICY)

push-skill: ## push an adapter to the Hub: make push-skill SKILL=apply_butter REPO=user/name
	$(BIN)/colada push-skill $(SKILL) $(REPO)

pull-skill: ## fetch an adapter from the Hub: make pull-skill REPO=user/name [SKILL=apply_butter]
	$(BIN)/colada pull-skill $(REPO) $(SKILL)

bench-policy: ## ACT-LoRA vs stock ACT: latency, switch time, adapter size, fine-tune speed
	HF_HUB_OFFLINE=1 $(BIN)/python -m pipeline.bench_policy

bench-skill: ## success before/after learning 2 new skills, ACT-LoRA vs full-fine-tune ACT [GPU=1: the camera config]
	HF_HUB_OFFLINE=1 $(BIN)/python -m pipeline.bench_skill $(if $(GPU),--gpu)

chat: ## talk with the robot in the kitchen [SCRIPT=file.yaml]
	HF_HUB_OFFLINE=1 $(BIN)/colada chat $(if $(SCRIPT),--script $(SCRIPT))

study: ## the paper's two-phase study: COLADA vs inverse-semantics vs inarticulate agents
	HF_HUB_OFFLINE=1 $(BIN)/colada study

agent-calibrate: ## fit the skill-lookup threshold on the shipped paraphrase set
	HF_HUB_OFFLINE=1 $(BIN)/colada agent-calibrate --write

viz: ## a dataset episode in Rerun: make viz SKILL=place_bread [EPISODE=0]
	HF_HUB_OFFLINE=1 $(BIN)/colada viz dataset $(SKILL) --episode $(or $(EPISODE),0)

viz-mcap: ## a raw recording in Rerun: make viz-mcap FILE=recordings/place_bread/episode_000000.mcap
	$(BIN)/colada viz mcap $(FILE)
