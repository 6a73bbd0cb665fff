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
fit:
  cabin:
    step-s: 10.0
    sensor-lag: false
  blower: {}
  heater-core: {}
  coolant: {}
  catalyst: {}
  heater: {}
  compressor:
    network: results/models/compressor_net.npz
    cv-runs: 10
validate:
  cabin: {}
diagnose:
  cabin: {}
  coolant: {}
report:
  max-heldout-days: 6
