# hystctl: every result is reproducible from configs/ with one command.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
HYST    := $(BIN)/hystctl
R       := results
SHARED  ?= ../shared
# What simulate, the studies and e2e synthesize or fit first; make studies runs synth and
# fit once, then its targets with these empty.
SYNTH_DEP ?= synth
FIT_DEP   ?= fit

.PHONY: setup test test-slow lint all studies fit invert synth simulate study study-extra diagnose diagnose-measured diagnose-sweep stability-pass e2e milling-50hz repetitive-50hz repetitive-1hz robust report bench clean

setup:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	$(BIN)/python -m hystctl.warmup

lint:
	$(BIN)/ruff check hystctl tests bench

test: lint
	$(BIN)/python -m pytest -q -m "not slow" -n 2

test-slow:
	$(BIN)/python -m pytest -q -m slow -n 2

# --- make all: the paper's results, the quick studies, the report (docs/make.md) ---
# --- make studies: the long studies and the slow tests (each target owns its lines) ---
# The synthetic fit beside the two measured fits (2 cores).
fit:
	@( $(HYST) fit configs/fit.yaml --out $(R)/fit.h5 --json > $(R)/fit.json ) & p=$$!; \
	if [ -d $(SHARED)/data/measured ]; then \
	  $(HYST) fit configs/fit-mnzn.yaml --out $(R)/fit-mnzn.h5 --json > $(R)/fit-mnzn.json && \
	  $(HYST) fit configs/fit-steel.yaml --out $(R)/fit-steel.h5 --json > $(R)/fit-steel.json \
	  || exit 1; \
	fi; wait $$p

invert:
	$(HYST) invert configs/invert.yaml --out $(R)/invert.h5 --json > $(R)/invert.json

# The four designs, H2 and H-infinity in parallel (2 cores).
synth:
	@pids=""; for k in h2 hinf; do ( \
	  for c in ii iii; do \
	    $(HYST) synth --$$k configs/synth.yaml --case case-$$c --out $(R)/synth-$$k-$$c.h5 \
	      --json > $(R)/synth-$$k-$$c.json || exit 1; \
	  done ) & pids="$$pids $$!"; done; \
	for p in $$pids; do wait $$p || exit 1; done

# Six closed-loop runs (Section 4), H2 and H-infinity in parallel (2 cores); case i uses
# the case ii design, case iii its own.  Exit 3: the run went unstable (flagged in its .h5);
# exit 2: it could not run (e.g. a controller that cannot be sampled at the control rate)
# -- the one-line reason is kept in sim-<case>-<kind>.err and the report says so.  Anything
# else stops make.  Then, supplementary: case iii driven by the case ii design, which shows
# what the case iii weighting (W_d iii) buys.
SIM = $(HYST) simulate
simulate: $(SYNTH_DEP)
	@pids=""; for k in h2 hinf; do ( \
	  for c in case-i case-ii case-iii; do \
	    s=$(R)/sim-$$c-$$k; rc=0; \
	    $(SIM) $$c configs/simulate.yaml --controller $$k --controllers $(R) --out $$s.h5 \
	      --json > $$s.json 2> $$s.err || rc=$$?; cat $$s.err >&2; \
	    case $$rc in 0|3) rm -f $$s.err;; 2) rm -f $$s.h5 $$s.json;; *) exit $$rc;; esac; \
	  done; \
	  s=$(R)/sim-case-iii-$$k-ii-design; \
	  $(SIM) case-iii configs/simulate.yaml --controller $$k --controller-file \
	    $(R)/synth-$$k-ii.h5 --out $$s.h5 --json > $$s.json || [ $$? -eq 3 ] ) & \
	  pids="$$pids $$!"; done; \
	for p in $$pids; do wait $$p || exit 1; done

# Studies beyond the paper (hystctl study); each writes study-<name>.h5/.json/.png.
# make all's quick ones: the 50 Hz study (8 syntheses) beside mismatch, delta-h and bias;
# study-extra (make studies): the stroke readings and the scale factor.
STUDY = $(HYST) study
study: $(SYNTH_DEP)
	@( $(STUDY) milling-50hz configs/study.yaml --controllers $(R) \
	    --out $(R)/study-milling-50hz.h5 --json > $(R)/study-milling-50hz.json ) & p=$$!; \
	for s in mismatch delta-h bias; do \
	  $(STUDY) $$s configs/study.yaml --controllers $(R) --out $(R)/study-$$s.h5 \
	    --json > $(R)/study-$$s.json || exit 1; \
	done; wait $$p

study-extra: $(SYNTH_DEP)
	@pids=""; for s in stroke scale-factor; do \
	  ( $(STUDY) $$s configs/study.yaml --controllers $(R) --out $(R)/study-$$s.h5 \
	    --json > $(R)/study-$$s.json ) & pids="$$pids $$!"; done; \
	for p in $$pids; do wait $$p || exit 1; done

# The generated set with a hidden effect (make all); the measured loops, when
# $(SHARED)/data/measured exists, the two materials in parallel (make studies).
diagnose:
	$(HYST) diagnose-synth $(R)/diagnose-data configs/diagnose.yaml --json > $(R)/diagnose-data.json
	$(HYST) diagnose $(R)/diagnose-data configs/diagnose.yaml --out $(R)/diagnose --json > $(R)/diagnose.json

diagnose-measured:
	@if [ -d $(SHARED)/data/measured ]; then \
	  ( $(HYST) diagnose $(SHARED)/data/measured/mnzn-ferrite configs/diagnose.yaml \
	      --out $(R)/diagnose-mnzn --json > $(R)/diagnose-mnzn.json ) & p=$$!; \
	  $(HYST) diagnose $(SHARED)/data/measured/m130-27s-steel configs/diagnose.yaml \
	    --out $(R)/diagnose-m130 --json > $(R)/diagnose-m130.json || exit 1; wait $$p; \
	fi

# Confusion matrix and null false-positive rate of diagnose, for the HEM, the
# Jiles-Atherton and the Bouc-Wen generator (6 seeds per effect, 40 null seeds each).
diagnose-sweep:
	$(HYST) diagnose-sweep --generator all --seeds 6 --null-seeds 40 --jobs 2 \
	  configs/diagnose.yaml --out $(R)/diagnose-sweep.h5 --json > $(R)/diagnose-sweep.json

# Every sweep set diagnosed as generated and times 1 + 1e-12 N(0, 1); exit 1 if a verdict
# moves (tests/stability_pass.py; about 2 hours on 2 processes, so not in make studies).
stability-pass:
	$(BIN)/python -m tests.stability_pass --generator all --jobs 2 --out $(R)/stability-pass.json

# End to end on one generated rod with a known effect (rate dependence), in the
# measured-data format: fit its slow major loop, diagnose every file, simulate case ii
# with the fitted model, then the closed-loop cost of the diagnosed extension (study
# discrepancy, 1 Hz and 50 Hz).  Beside it, the round trip of make fit's own synthetic
# fit against the set that generated it.
E2E = $(R)/e2e
e2e: $(SYNTH_DEP) $(FIT_DEP)
	$(HYST) diagnose-synth $(E2E)-data configs/diagnose-e2e.yaml --json > $(E2E)-data.json
	$(HYST) fit configs/fit.yaml --data $(E2E)-data/major_1Hz.csv \
	  --validate $(E2E)-data/minor_moderate_1Hz.csv --out $(E2E)-fit.h5 --json > $(E2E)-fit.json
	$(HYST) diagnose $(E2E)-data configs/diagnose-e2e.yaml --out $(E2E)-diagnose \
	  --json > $(E2E)-diagnose.json
	for k in h2 hinf; do \
	  $(SIM) case-ii configs/simulate.yaml --controller $$k --controllers $(R) \
	    --model $(E2E)-fit.h5 --out $(E2E)-sim-case-ii-$$k.h5 --json \
	    > $(E2E)-sim-case-ii-$$k.json || exit 1; \
	done
	$(STUDY) discrepancy $(E2E)-diagnose/diagnose.h5 configs/study.yaml --controllers $(R) \
	  --out $(R)/study-discrepancy.h5 --json > $(R)/study-discrepancy.json
	$(STUDY) round-trip $(R)/fit.h5 configs/study.yaml --controllers $(R) \
	  --out $(R)/study-round-trip.h5 --json > $(R)/study-round-trip.json

# The real task, 3000 rpm (a 50 Hz stroke), with the feedforward structure: the paper's
# feedback designs (configs/synth.yaml) plus the model-based feedforward of the known
# reference; every case for H2 and H-infinity, then the +-10 % mismatch study of the
# H2 design (the better nominal case ii).  Results in $(R)/feedforward.
FF = $(R)/feedforward
# ... and the synthesized 2-DOF structure (configs/synth-2dof-50hz.yaml, W_d ii and iii
# designs as for 1-DOF), in $(R)/2dof.
TD = $(R)/2dof
milling-50hz:
	@mkdir -p $(FF)
	for k in h2 hinf; do for c in ii iii; do \
	  $(HYST) synth --$$k configs/synth.yaml --case case-$$c --structure feedforward \
	    --out $(FF)/synth-$$k-$$c.h5 --json > $(FF)/synth-$$k-$$c.json || exit 1; \
	done; done
	for k in h2 hinf; do for c in case-i case-ii case-iii; do \
	  $(SIM) $$c configs/simulate-50hz.yaml --controller $$k --controllers $(FF) \
	    --out $(FF)/sim50-$$c-$$k.h5 --json > $(FF)/sim50-$$c-$$k.json || [ $$? -eq 3 ] || exit 1; \
	done; done
	$(STUDY) mismatch configs/study-50hz.yaml --controller h2 --controllers $(FF) \
	  --out $(FF)/study-mismatch.h5 --json > $(FF)/study-mismatch.json
	@mkdir -p $(TD)
	for k in h2 hinf; do \
	  for c in ii iii; do \
	    $(HYST) synth --$$k configs/synth-2dof-50hz.yaml --case case-$$c --structure 2dof \
	      --out $(TD)/synth-$$k-$$c.h5 --json > $(TD)/synth-$$k-$$c.json || exit 1; \
	  done; \
	  for c in case-i case-ii case-iii; do \
	    $(SIM) $$c configs/simulate-50hz.yaml --controller $$k --controllers $(TD) \
	      --out $(TD)/sim50-$$c-$$k.h5 --json > $(TD)/sim50-$$c-$$k.json || [ $$? -eq 3 ] || exit 1; \
	  done; \
	done
	$(STUDY) mismatch configs/study-50hz.yaml --controller h2 --controllers $(TD) \
	  --out $(TD)/study-mismatch.h5 --json > $(TD)/study-mismatch.json

# The real task with a repetitive controller (hystctl.control.repetitive): the 2-DOF
# feedback of configs/synth-2dof-50hz.yaml plus a plug-in repetitive part, the whole
# controller in configs/synth-repetitive-50hz.yaml; cases ii and iii for H2 and
# H-infinity, then the 200-draw +-10 % mismatch studies of both cases.  Results in
# $(R)/repetitive.
RC = $(R)/repetitive
repetitive-50hz:
	@mkdir -p $(RC)
	for k in h2 hinf; do for c in ii iii; do \
	  $(HYST) synth --$$k configs/synth-repetitive-50hz.yaml --case case-$$c \
	    --out $(RC)/synth-$$k-$$c.h5 --json > $(RC)/synth-$$k-$$c.json || exit 1; \
	done; done
	for k in h2 hinf; do for c in case-ii case-iii; do \
	  $(SIM) $$c configs/simulate-repetitive-50hz.yaml --controller $$k --controllers $(RC) \
	    --out $(RC)/sim50-$$c-$$k.h5 --json > $(RC)/sim50-$$c-$$k.json || [ $$? -eq 3 ] || exit 1; \
	done; done
	for k in h2 hinf; do \
	  $(STUDY) mismatch configs/study-repetitive-50hz.yaml --controller $$k --controllers $(RC) \
	    --workers 2 --out $(RC)/study-mismatch-ii-$$k.h5 --json > $(RC)/study-mismatch-ii-$$k.json || exit 1; \
	  $(STUDY) mismatch configs/study-repetitive-50hz-iii.yaml --controller $$k --controllers $(RC) \
	    --workers 2 --out $(RC)/study-mismatch-iii-$$k.h5 --json > $(RC)/study-mismatch-iii-$$k.json || exit 1; \
	done

# The paper's 1 Hz stroke with the repetitive part on the mismatch-robust feedforward
# design (configs/synth-repetitive-1hz.yaml): case ii for both kinds and the 200-draw
# mismatch study, each with and without the repetitive part (the same design from
# configs/synth-robust.yaml, in $(RC1)/off; files *-off, sim1off-*), on the same loop
# (configs/simulate-repetitive-1hz.yaml).  Results in $(R)/repetitive-1hz.
RC1 = $(R)/repetitive-1hz
repetitive-1hz:
	@mkdir -p $(RC1)/off
	for k in h2 hinf; do \
	  $(HYST) synth --$$k configs/synth-repetitive-1hz.yaml --case case-ii \
	    --out $(RC1)/synth-$$k-ii.h5 --json > $(RC1)/synth-$$k-ii.json || exit 1; \
	  $(HYST) synth --$$k configs/synth-robust.yaml --case case-ii \
	    --out $(RC1)/off/synth-$$k-ii.h5 --json > $(RC1)/off/synth-$$k-ii.json || exit 1; \
	  for d in "$(RC1) sim1" "$(RC1)/off sim1off"; do set -- $$d; \
	    $(SIM) case-ii configs/simulate-repetitive-1hz.yaml --controller $$k --controllers $$1 \
	      --out $(RC1)/$$2-case-ii-$$k.h5 --json > $(RC1)/$$2-case-ii-$$k.json || [ $$? -eq 3 ] || exit 1; \
	  done; \
	  $(STUDY) mismatch configs/study-repetitive-1hz.yaml --controller $$k --controllers $(RC1) \
	    --workers 2 --out $(RC1)/study-mismatch-ii-$$k.h5 --json > $(RC1)/study-mismatch-ii-$$k.json || exit 1; \
	  $(STUDY) mismatch configs/study-repetitive-1hz.yaml --controller $$k --controllers $(RC1)/off \
	    --workers 2 --out $(RC1)/study-mismatch-ii-$$k-off.h5 --json > $(RC1)/study-mismatch-ii-$$k-off.json || exit 1; \
	done

# The mismatch-robust design: the seeded weight search (100 candidates x 200 draws, both
# controllers, through the run engine on 2 workers; results content-addressed in
# $(R)/store, so a rerun reuses them), then the shipped tuned weights
# (configs/synth-robust.yaml) synthesized and judged over 200 draws for each controller.
RB = $(R)/robust
robust:
	$(STUDY) robust configs/study.yaml --controllers $(R) --workers 2 \
	  --out $(R)/study-robust.h5 --json > $(R)/study-robust.json
	@mkdir -p $(RB)
	for k in h2 hinf; do \
	  $(HYST) synth --$$k configs/synth-robust.yaml --structure feedforward \
	    --out $(RB)/synth-$$k-ii.h5 --json > $(RB)/synth-$$k-ii.json || exit 1; \
	  $(STUDY) mismatch configs/study-robust.yaml --controller $$k --controllers $(RB) \
	    --workers 2 --out $(RB)/study-mismatch-$$k.h5 --json > $(RB)/study-mismatch-$$k.json \
	    || exit 1; \
	done

report:
	$(HYST) report $(R) --out $(R)/report.md --json > $(R)/report.json

# make all: the paper's results (fit, Figure 7, the four designs, the six Section 4
# runs), the quick studies and the generated-set diagnosis, then the report; minutes
# (docs/make.md).  make studies: everything else, hours; then the report again, whole.
all:
	@mkdir -p $(R)
	@start=$$(date +%s); echo $$start > $(R)/make-all.start; \
	$(MAKE) --no-print-directory fit invert synth simulate study diagnose report && \
	echo "make all: finished in $$(( $$(date +%s) - start )) s"

studies:
	@mkdir -p $(R); rm -f $(R)/make-all.start
	@start=$$(date +%s); \
	for t in "fit synth" study-extra diagnose-measured e2e milling-50hz repetitive-50hz \
	    repetitive-1hz robust diagnose-sweep test-slow report; do \
	  s=$$(date +%s); $(MAKE) --no-print-directory $$t SYNTH_DEP= FIT_DEP= || exit 1; \
	  echo "make studies: $$t took $$(( $$(date +%s) - s )) s"; \
	done; echo "make studies: finished in $$(( $$(date +%s) - start )) s"

bench:
	$(BIN)/python -m bench.run --out $(R)/bench.json

clean:
	rm -rf $(R)/*.h5 $(R)/*.png $(R)/*.json $(R)/report.md $(R)/e2e-data $(R)/e2e-diagnose $(R)/feedforward $(R)/repetitive $(R)/repetitive-1hz $(R)/robust $(R)/store

# docs/config.md: the config reference, generated from the config dataclasses' docstrings
# (tests/test_config_reference.py fails when it is stale).
.PHONY: docs
docs:
	$(BIN)/python -m hystctl.config_reference > docs/config.md
