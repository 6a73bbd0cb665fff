# thermid pipeline settings, read by dvc.yaml (`dvc params diff` shows their changes).
# Every stage is a plain thermid command: run it by hand with the same options.
# Keys are the CLI option names (dvc unpacks each block into --key value; false flags
# are left out). Day ids look like dates: always quote them, e.g.
#   days: 'V01/2026-02-10_thermal_mass,V02/2026-02-10_thermal_mass'
# The executor and the Dask cluster address are machine settings and stay out of here:
#   thermid ingest --all data/raw --lake lake --executor dask --address tcp://host:8786
ingest:
  grid-s: 1.0
  max-gap-s: 30.0
# the cabin fit's settings; its model structure (effects, free parameters and their start
# values, sensor lag, plug-in effects) is models/cabin.yaml
fit_cabin:
  step-s: 10.0
fit:
  blower: {}
  heater-core: {}
  # coolant, catalyst (and fit_heater below) fit each vehicle separately (`vehicle: V01`
  # restricts, `pooled: true` fits the fleet as one) and hold out per vehicle the last
  # `holdout` days of the validation scenario in test-day order (`holdout-days` names
  # them). On the sample fleet: coolant fits both cruises, the -10 degC drive and the
  # five catalyst days (their engine-off cool-downs, two at idle, identify the loss at
  # standstill) and holds out the -4 degC drive; catalyst fits -10/80, -5/idle, 20/50
  # (degC, km/h) and holds out 5/30 and 12/idle. The coolant fit's heater-core draw takes
  # each vehicle's blower curve from its flow-bench days in the lake (`blower:
  # results/fits/blower.json` would give one curve to every vehicle).
  coolant:
    holdout: 1
  catalyst:
    holdout: 2
    sensor-tau-s: 5.0
  compressor:
    network: results/models/compressor_net.npz
    cv-runs: 10
fit_heater:
  holdout: 1
validate:
  cabin: {}
diagnose:
  cabin: {}
  coolant: {}
# Chapter 5 (thesis §5.1-§5.3): the 10x10x10 grid; a small Monte Carlo so `make demo`
# stays a few minutes (the thesis used n: 50; up to 100,000 on a cluster:
#   thermid montecarlo --n 100000 --executor dask --address tcp://host:8786).
# Promises are delivered on the truth vehicle the days' testbench truth records name
# (its fleet seed and hidden effects); real days get the promises and their bands alone.
optimize:
  optimiser: grid
  grid-n: 10
montecarlo:
  n: 50
  seed: 0
  vehicle: V01
  grid-n: 10
  strategies: integrated,coordinated
  robust-draws: 32
  robust-seed: 0
report:
  max-heldout-days: 6
