# thermid pipeline: a thin layer over the CLI (settings in params.yaml).
# Each stage runs the same by hand, e.g.
#   thermid fit cabin --lake lake --out results/fits/cabin.json --model models/cabin.yaml --step-s 10.0
# The cabin model's structure (effects, free/fixed parameters, sensor lag, plug-in effect
# files) is the tracked file models/cabin.yaml: `thermid extend --effect X --accept` writes
# an accepted extension there, `dvc repro` refits it, `dvc metrics diff` shows the change.
# Input: raw test-day folders under data/raw (`thermid testbench make-sample --out data/raw`
# or real days); `python -m thermid.demo` writes the sample and runs `dvc repro`.
stages:
  ingest:
    # the lake persists between runs: the CLI skips days whose raw files are unchanged
    cmd: thermid ingest --all data/raw --lake lake ${ingest}
    deps:
      - data/raw
      - thermid/pipelines
      - thermid/data_schema
      - thermid/vehicles
    params:
      - ingest
    outs:
      - lake:
          persist: true
          cache: false
  fit-cabin:
    # its own stage (not in the foreach below) because only it depends on a model file
    cmd: thermid fit cabin --lake lake --out results/fits/cabin.json --model models/cabin.yaml ${fit_cabin}
    deps:
      - lake
      - models/cabin.yaml
      - thermid/ident
      - thermid/sim
    params:
      - fit_cabin
    outs:
      - results/fits/cabin.json:
          cache: false
  fit:
    foreach: ${fit}
    do:
      cmd: thermid fit ${key} --lake lake --out results/fits/${key}.json ${item}
      deps:
        - lake
        - thermid/ident
        - thermid/sim
      params:
        - fit.${key}
      outs:
        - results/fits/${key}.json:
            cache: false
  fit-heater:
    # the heater energy check predicts each vehicle's held-out drives with that vehicle's
    # coolant fit, so this fit follows fit@coolant
    cmd: thermid fit heater --lake lake --coolant-fit results/fits/coolant.json --out results/fits/heater.json ${fit_heater}
    deps:
      - lake
      - results/fits/coolant.json
      - thermid/ident
      - thermid/sim
    params:
      - fit_heater
    outs:
      - results/fits/heater.json:
          cache: false
  validate:
    foreach: ${validate}
    do:
      cmd: thermid validate --lake lake --fit results/fits/${key}.json --out results/validation/${key}.json ${item}
      deps:
        - lake
        - results/fits/${key}.json
        - thermid/ident
      params:
        - validate.${key}
      outs:
        - results/validation/${key}.json:
            cache: false
  diagnose:
    foreach: ${diagnose}
    do:
      cmd: thermid diagnose --lake lake --fit results/fits/${key}.json --out results/diagnosis/${key}.json ${item}
      deps:
        - lake
        - results/fits/${key}.json
        - thermid/ident
      params:
        - diagnose.${key}
      outs:
        - results/diagnosis/${key}.json:
            cache: false
  optimize:
    # §5.1 / §5.2 on every vehicle's fitted model (Tables 5.2, 5.3, 5.4; Figs. 5.4-5.8);
    # recommendations replayed on the truth vehicle the days' testbench truth records name
    # (none for real days: the promises and their bands alone)
    cmd: thermid optimize --fits results/fits --lake lake --out results/chapter5/optimize.json ${optimize}
    deps:
      - results/fits
      - lake
      - thermid/sim
      - thermid/testbench
      - thermid/ident/vehicle_model.py
    params:
      - optimize
    outs:
      - results/chapter5/optimize.json:
          cache: false
  montecarlo:
    # §5.3 with the demo's small N (params.yaml); the executor stays on the command line
    cmd: thermid montecarlo --fits results/fits --lake lake --out results/chapter5/montecarlo.json ${montecarlo}
    deps:
      - results/fits
      - lake
      - thermid/sim
      - thermid/testbench
      - thermid/ident/vehicle_model.py
    params:
      - montecarlo
    outs:
      - results/chapter5/montecarlo.json:
          cache: false
  report:
    cmd:
      - thermid metrics --results results --lake lake --out metrics.json
      - thermid report --results results --lake lake --out reports_out/report.html ${report}
    deps:
      - lake
      - results/fits
      - results/validation
      - results/diagnosis
      - results/chapter5
      - thermid/reports
    params:
      - report
    outs:
      - reports_out/report.html:
          cache: false
    metrics:
      - metrics.json:
          cache: false
          persist: true
