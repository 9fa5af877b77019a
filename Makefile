# capslight — `make help` lists the targets. Every target installs what it needs first.
SHELL := /bin/bash
.DEFAULT_GOAL := help

PYTHON ?= python3.11
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DATA   ?= data/synth
# Arguments passed through to Hydra, e.g. `make train ARGS="trainer.max_steps=100"`.
ARGS   ?=
export PYTHONHASHSEED ?= 0
# CPU_ISA=avx2: PyTorch's CPU kernels capped at AVX2 (ATen and oneDNN) in every target, so that a newer CPU stands in
# for an AVX2-only one, in speed and in its kernels (docs/results/precision.md); trainer.precision=auto then trains
# in fp32. Unset: the CPU's own instruction sets.
CPU_ISA ?=
ifeq ($(CPU_ISA),avx2)
export ATEN_CPU_CAPABILITY := avx2
export ONEDNN_MAX_CPU_ISA := AVX2
else ifneq ($(CPU_ISA),)
$(error CPU_ISA=$(CPU_ISA) is not supported: avx2, or leave it unset)
endif

help: ## Show this help
	@grep -hE '^[a-zA-Z_-]+:.*?## ' $(MAKEFILE_LIST) | awk 'BEGIN {FS = ":.*?## "}; {printf "  \033[36m%-12s\033[0m %s\n", $$1, $$2}'

# The venv is rebuilt only when pyproject.toml changes (the stamp is newer otherwise).
$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null || { echo "error: $(PYTHON) not found (set PYTHON=...)"; exit 1; }
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev,peers]'
	@touch $(STAMP)

setup: $(STAMP) ## Create .venv and install capslight with its dev tools (idempotent)

$(DATA)/.complete: | $(STAMP)
	$(VENV)/bin/capslight-data synth out=$(DATA)

data: $(DATA)/.complete ## Build the embedded default dataset (synthetic pose pairs) if absent

# The training sets of the synth_* training levers (conf/research/lever/): the default build with one generator lever
# each.
$(DATA)_geometric/.complete: | $(STAMP)
	$(VENV)/bin/capslight-data synth out=$(DATA)_geometric inplane_deg=30 scale_range=0.8,1.25

$(DATA)_textures/.complete: | $(STAMP)
	$(VENV)/bin/capslight-data synth out=$(DATA)_textures textures=mixed pairs_per_scene=4

# synth_large: 4x the training pairs, the photographs and the procedural bank, <= 4 pairs a scene; train split only
$(DATA)_large/.complete: | $(STAMP)
	$(VENV)/bin/capslight-data synth out=$(DATA)_large pairs=4000 textures=mixed pairs_per_scene=4 splits=train

# synth_rotzoom: the default build's training scenes and cameras, each view rolled (+-45 deg) and zoomed (0.63-1.6x);
# lever synth_mix pools it with the default pairs
$(DATA)_rotzoom/.complete: | $(STAMP)
	$(VENV)/bin/capslight-data synth out=$(DATA)_rotzoom inplane_deg=45 scale_range=0.63,1.6 splits=train

# synth_exposure: the default build's training pairs (same scenes, cameras and pairs), each view's radiance times an
# exposure factor in 0.2-1 (log-uniform) before its photometric changes: the brightness changes of a light-level series
$(DATA)_exposure/.complete: | $(STAMP)
	$(VENV)/bin/capslight-data synth out=$(DATA)_exposure exposure_range=0.2,1 splits=train

data-levers: data $(DATA)_geometric/.complete $(DATA)_textures/.complete $(DATA)_large/.complete $(DATA)_rotzoom/.complete $(DATA)_exposure/.complete ## Build the datasets of the synth_* training levers (conf/research/lever/)

train: setup data ## Train the CPU recipe (experiment=cpu_default) on the embedded dataset, evaluate against SIFT, say where results are
	$(VENV)/bin/capslight-train experiment=cpu_default data.root=$(DATA) $(ARGS)

train-long: setup data ## make train's recipe longer (experiment=train_long: 4400 steps within 75 min of training), learning curve and SIFT table
	$(VENV)/bin/capslight-train experiment=train_long data.root=$(DATA) $(ARGS)

# The real corpus (docs/real-corpus.md): CORPUS holds scene folders (default: the 6 collections of
# ../shared/data/train_photos; the full real_v1 corpus is rebuilt from conf/corpus/real_v1.yaml), VAL_SCENES are held
# out of training. The shards go to REAL_DATA.
CORPUS     ?= ../shared/data/train_photos
VAL_SCENES ?= et
REAL_DATA  ?= data/real
NOW        := $(shell date +%Y-%m-%d_%H-%M-%S)
REAL_RUN   ?= outputs/train/real/$(NOW)
real-data: setup ## Build the real corpus's pose shards: make real-data [CORPUS=dir VAL_SCENES=a,b REAL_DATA=dir]
	$(VENV)/bin/capslight-data corpus root=$(CORPUS) out=$(REAL_DATA) val_scenes=$(VAL_SCENES)

# The fine-tuned network is blended with the weights it started from (REAL_BLEND: its share; 1 = no blend) and the
# blend is what make eval-real scores: it keeps what the start did well (docs/results/real.md#the-blend).
REAL_BLEND ?= 0.5
train-real: setup data $(DATA)_rotzoom/.complete real-data ## Learn from real photos (experiment=real: the shipped weights + corpus + embedded and rolled pairs, blended with the start), then make eval-real [STEER=1]
	$(VENV)/bin/capslight-train experiment=real data.root=$(REAL_DATA) hydra.run.dir=$(REAL_RUN) $(ARGS)
	$(PY) -m capslight.pretrained ckpt=$(REAL_RUN)/checkpoints/last.ckpt blend_with=init blend_alpha=$(REAL_BLEND) \
	  out=$(REAL_RUN)/checkpoints/blended.pt
	$(MAKE) --no-print-directory eval-real CKPT=$(REAL_RUN)/checkpoints/blended.pt REAL=$(REAL)

levers: setup data-levers ## The lever sweep: one training lever at a time vs the CPU default, aggregated table
	$(VENV)/bin/capslight-train -m research=levers data.root=$(DATA) $(ARGS)

fidelity: setup data ## The fidelity sweep: one switch toward the authors' implementation at a time, aggregated table
	$(VENV)/bin/capslight-train -m research=fidelity data.root=$(DATA) $(ARGS)

ablate: setup data ## Hydra multirun over ablation x supervision on the embedded dataset, aggregated table + plot
	$(VENV)/bin/capslight-train -m experiment=ablate data.root=$(DATA) $(ARGS)

# CAPS against SIFT on the real sets of ../shared/data, with the settings of the peers table (docs/results/peers.md:
# 640 px, 1024 keypoints, mutual NN): HPatches-layout MMA (homography/), relative pose AUC (both Strecha scenes of
# pose/), and the SfM smoke test of sfm/sacre_coeur at SFM_SEEDS COLMAP seeds from 0 (the same matches mapped at each:
# one seed of ten photos does not rank two methods, docs/results/real.md#the-sfm-smoke-test-over-ten-seeds).
REAL   ?= ../shared/data
SFM_SEEDS ?= 5
CKPT   ?=
# FRAMES=1: CAPS with the test-time frame search (not the paper's; docs/results/frame-search.md).
FRAME_ARGS = 'method.frame_rotations_deg=[0,45,-45,90,-90]' 'method.frame_scales=[1,1.41,2,0.71,0.5]'
# STEER=1: CAPS steered by each SIFT keypoint's orientation and size (not the paper's; docs/results/steering.md).
STEER_ARGS = method.steer_rotation_bins=8 'method.steer_scales=[2,1.41,1,0.71,0.5,0.35,0.25]' method.steer_canonical_size=5.2 \
  method.steer_keep_upright=true
EVAL_REAL_ARGS = benchmark.resize=640 benchmark.max_keypoints=1024 'methods=[caps,sift]' $(if $(CKPT),ckpt=$(CKPT)) \
  $(if $(FRAMES),$(FRAME_ARGS)) $(if $(STEER),$(STEER_ARGS)) $(ARGS)
eval-real: setup ## CAPS vs SIFT on ../shared/data: make eval-real [CKPT=run/checkpoints/last.ckpt (default: the shipped weights)] [STEER=1] [FRAMES=1] [OUT=dir] [REAL=dir] [SFM_SEEDS=5]
	@test -z "$(CKPT)" -o -f "$(CKPT)" || { echo "error: CKPT=$(CKPT) is not a file"; exit 2; }
	@test -d "$(REAL)/homography" -a -d "$(REAL)/pose" -a -d "$(REAL)/sfm/sacre_coeur" || { echo "error: $(REAL)/homography, $(REAL)/pose or $(REAL)/sfm/sacre_coeur not found (REAL=...)"; exit 2; }
	@test -z "$(STEER)" -o -z "$(FRAMES)" || { echo "error: STEER=1 and FRAMES=1 do not combine (steering and the frame search); give one"; exit 2; }
	$(eval OUT ?= $(if $(CKPT),$(abspath $(dir $(CKPT))..),outputs/pretrained)/eval_real$(if $(FRAMES),_frames)$(if $(STEER),_steer))
	$(VENV)/bin/capslight-eval benchmark=hpatches benchmark.root=$(REAL)/homography $(EVAL_REAL_ARGS) \
	  output_dir=$(OUT)/hpatches
	for scene in strecha_fountain_p11 strecha_herz_jesus_p8; do \
	  $(VENV)/bin/capslight-eval benchmark=pose benchmark.root=$(REAL)/pose/$$scene $(EVAL_REAL_ARGS) \
	    output_dir=$(OUT)/pose_$$scene || exit 1; \
	done
	$(VENV)/bin/capslight-eval benchmark=sfm benchmark.root=$(REAL)/sfm/sacre_coeur benchmark.seed=0 \
	  benchmark.num_seeds=$(SFM_SEEDS) $(EVAL_REAL_ARGS) \
	  output_dir=$(OUT)/sfm_sacre_coeur
	cat $(OUT)/hpatches/results.md $(OUT)/pose_*/results.md $(OUT)/sfm_sacre_coeur/results.md > $(OUT)/summary.md
	@echo "[capslight] CAPS vs SIFT on $(REAL): $(OUT)/summary.md"

weights: setup ## The shipped weights from a checkpoint: make weights CKPT=run/checkpoints/last.ckpt PROVENANCE=file.json [BLEND=alpha: blended with the weights the run started from] [OUT=file]
	@test -f "$(CKPT)" || { echo "error: weights needs CKPT=path/to/a/capslight/checkpoint.ckpt"; exit 2; }
	$(PY) -m capslight.pretrained ckpt=$(CKPT) $(if $(PROVENANCE),provenance=$(PROVENANCE)) \
	  $(if $(BLEND),blend_with=init blend_alpha=$(BLEND)) $(if $(OUT),out=$(OUT))

eval: setup ## Evaluate: make eval ARGS="benchmark=hpatches benchmark.root=../shared/data/homography method=sift"
	$(VENV)/bin/capslight-eval $(ARGS)

test: setup ## Run the test suite (fast tests; slow ones with `make test-slow`)
	$(PY) -m pytest -m "not slow and not gpu" -q --durations=15 $(ARGS)

test-slow: setup ## Run only the slow tests
	$(PY) -m pytest -m "slow" -q $(ARGS)

bench: setup ## Speed and memory benchmarks (JSON + markdown under experiments/bench/)
	$(PY) -m capslight.perf $(ARGS)

mutate: setup ## Mutation testing (mutmut; not in `make test`): MUTATE_BUDGET=1800 s, ARGS="capslight.geometry*" for one module
	$(PY) -m pip install --quiet -e '.[mutate]'
	-OMP_NUM_THREADS=1 timeout $(or $(MUTATE_BUDGET),1800) $(VENV)/bin/mutmut run --max-children 2 $(ARGS)
	$(PY) tools/mutation_score.py

lint: setup ## ruff check
	$(VENV)/bin/ruff check src tests

clean: ## Remove the venv, generated data and run outputs
	rm -rf $(VENV) outputs multirun data .pytest_cache build
	find . -name __pycache__ -type d -prune -exec rm -rf {} +

.PHONY: help setup data data-levers real-data train-real train train-long levers fidelity ablate weights eval eval-real test test-slow bench mutate lint clean
