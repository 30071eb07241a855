# Two entry points for a fresh machine with Python 3.11 (see README):
#   make demo   set up .venv and run the main job: Ori / SafeExp / MORTAR on PyBullet cube_stack
#   make test   set up .venv and run the test suite
PYTHON ?= python3.11
# Extra pip options, e.g. PIP_INSTALL_ARGS="--extra-index-url https://download.pytorch.org/whl/cpu"
# where pip would otherwise pick torch's CUDA build (PIP_* environment variables pass through too).
PIP_INSTALL_ARGS ?=
VENV   := .venv
BIN    := $(VENV)/bin

RQ1_TRAJECTORIES ?= 2000

.PHONY: setup demo test bench report rq1 alpha safeexp scaling grid clean

$(BIN)/mortar-bench: pyproject.toml
	@command -v $(PYTHON) >/dev/null || { echo "error: $(PYTHON) not found; mortar-bench needs Python 3.11 (set PYTHON=...)"; exit 2; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet $(PIP_INSTALL_ARGS) -e ".[all,ray,dev]"
	@touch $@

setup: $(BIN)/mortar-bench

demo: setup
	$(BIN)/mortar-bench run --backend pybullet --task cube_stack

# The suite on TEST_WORKERS processes (pytest-xdist); a module that builds one shared pipeline
# stays on one worker (xdist_group). TEST_WORKERS=0 runs it in this process.
TEST_WORKERS ?= 2
test: setup
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadgroup

# Speed figures for the README, each measured against its baseline in the same run:
# env.step vs raw physics (step_speed.json), MORTAR vs torch autograd and every repairer side by side
# (repair_speed.json; the table in repairers.md).
# Both files are written even when a target is missed; the missed target fails the target.
bench: setup
	@mkdir -p results/benchmarks
	@status=0; for name in step_speed repair_speed; do \
	    $(BIN)/python -m pytest tests/benchmarks/test_$$name.py --benchmark-only -s \
	        --benchmark-json=results/benchmarks/$$name.json.tmp || status=1; \
	    mv results/benchmarks/$$name.json.tmp results/benchmarks/$$name.json; \
	done; \
	$(BIN)/python -m mortar_bench.report.speed results/benchmarks/repair_speed.json results/benchmarks/repairers.md; \
	$(BIN)/python -m mortar_bench.step_profile --out results/benchmarks/step_profile.md || status=1; \
	exit $$status

# Cross-backend table (results/backends.md, .json), with the speed figures of the last `make bench`.
report: setup
	$(BIN)/mortar-bench backends-report --episodes 50

# RQ1: noisy datasets (git-ignored .cache/) and predictors for every task on MuJoCo with the
# scripted controllers and the zoo's policies; the JSON summaries and the table go to results/.
# Cells already done are skipped, so an interrupted run resumes.
rq1: setup
	$(BIN)/mortar-bench rq1 --backend mujoco --trajectories $(RQ1_TRAJECTORIES)

# The patch scale α: repair-eval of the noisy scripted policy with each α on the predictors
# of `make rq1` (results/alpha/; the README's α table).
ALPHA_TASKS ?= cube_stack ball_balance peg_in_hole
alpha: setup
	@mkdir -p results/alpha
	@for task in $(ALPHA_TASKS); do for a in 0.5 1 2; do \
	    out=results/alpha/mujoco_$${task}_alpha$$a.json; \
	    $(BIN)/mortar-bench repair-eval --predictor .cache/predictors/mujoco_$${task}_scripted_standard.pt \
	        --episodes 100 --alpha $$a --json > $$out.tmp && mv $$out.tmp $$out || exit 1; \
	done; done

# SafeExp's held-out R² per task on MuJoCo: 300 noisy trajectories of the scripted controller
# (σ per task below, success 0.4–0.8), one safety layer per spec (results/safeexp/, table in safeexp.md).
SAFEEXP_NOISE ?= point_reach:6.4 cube_stack:0.4 peg_in_hole:0.4 ball_balance:0.6 ball_catch:0.8
safeexp: setup
	@mkdir -p results/safeexp .cache/datasets
	@for pair in $(SAFEEXP_NOISE); do task=$${pair%%:*}; sigma=$${pair##*:}; \
	    data=.cache/datasets/safeexp_mujoco_$$task.npz; out=results/safeexp/mujoco_$$task.json; \
	    [ -f $$data ] || $(BIN)/mortar-bench collect --backend mujoco --task $$task --trajectories 300 \
	        --noise $$sigma --out $$data --json > /dev/null || exit 1; \
	    $(BIN)/mortar-bench fit-safeexp --dataset $$data --out-dir .cache/safeexp --json > $$out.tmp \
	        && mv $$out.tmp $$out || exit 1; \
	done
	$(BIN)/python -m mortar_bench.report.safeexp results/safeexp results/safeexp.md

# Sweep scaling on this machine: the same 4 quick cells (MuJoCo ball_catch, zoo PPO and TRPO, 2 seeds:
# two noise searches, four datasets, four cells of equal size) with 1 and 2 workers, local pool and
# Ray, each from an empty cache (results/scaling.json).
SCALING_DIR ?= .cache/scaling
scaling: setup
	@rm -rf $(SCALING_DIR); mkdir -p $(SCALING_DIR)
	@for executor in local ray; do for jobs in 1 2; do run=$(SCALING_DIR)/$$executor$$jobs; \
	    start=$$(date +%s.%N); \
	    $(BIN)/mortar-bench sweep --backends mujoco --tasks ball_catch --algos ppo,trpo --seeds 2 --profile quick \
	        --executor $$executor --jobs $$jobs --out $$run/cells --cache $$run/cache --json > $$run.json || exit 1; \
	    echo "$$executor $$jobs $$(date +%s.%N) $$start" >> $(SCALING_DIR)/times.txt; \
	done; done
	@# the machine's own ceiling: the same rollout alone, then two at once, each on one thread as a worker is
	@roll="env OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 $(BIN)/mortar-bench rollout --backend mujoco --task ball_catch --policy zoo:ppo --episodes 60 --json"; \
	start=$$(date +%s.%N); $$roll > /dev/null; one=$$(date +%s.%N); \
	$$roll > /dev/null & $$roll > /dev/null; wait; two=$$(date +%s.%N); \
	echo "ceiling $$start $$one $$two" >> $(SCALING_DIR)/times.txt
	$(BIN)/python -m mortar_bench.report.scaling $(SCALING_DIR) results/scaling.json
	$(BIN)/python -m mortar_bench.report.projection $(SCALING_DIR) results/benchmarks/repair_speed.json \
	    results/scaling.json results/cells > results/projection.md.tmp && mv results/projection.md.tmp results/projection.md

# The committed grid (results/cells/, results/REPORT.md): one backend x task at a time so that cells
# land progressively; finished cells are skipped, so an interrupted run resumes where it stopped.
GRID_BACKENDS ?= mujoco pybullet
GRID_FAULTS ?= none action-noise
GRID_TASKS ?= point_reach cube_stack peg_in_hole ball_balance ball_catch
# More methods over finished cells run only the added ones (docs/harness.md), e.g.
# make grid GRID_METHODS=none,safeexp,mortar,mortar+,sham
GRID_METHODS ?= none,safeexp,mortar
grid: setup
	@for fault in $(GRID_FAULTS); do for backend in $(GRID_BACKENDS); do for task in $(GRID_TASKS); do \
	    $(BIN)/mortar-bench sweep --backends $$backend --tasks $$task --algos ppo,trpo --faults $$fault \
	        --seeds 3 --profile standard --methods $(GRID_METHODS) --out results/cells; \
	done; done; done
	$(BIN)/mortar-bench report results/cells --out results

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .benchmarks
