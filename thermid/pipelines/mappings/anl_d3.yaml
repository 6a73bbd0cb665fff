# ANL D3 (Downloadable Dynamometer Database) chassis-dyno 1 Hz text export.
# Columns carry their unit in brackets; this file maps them onto canonical channels.
name: anl_d3
description: Argonne D3 chassis dynamometer test, 1 Hz (e.g. 2018 Toyota Camry)
format: csv
csv:
  delimiter: null        # sniffed: the D3 export is tab- or comma-separated
time:
  column: "Time[s]"
  unit: s
columns:
  "Dyno_Spd[mph]":
    channel: vehicle_speed_m_s
    unit: mph
  "Eng_FuelFlow_Direct_DI[ccps]":
    channel: fuel_rate_kg_s
    unit: ccps
    density_kg_m3: 745.0   # gasoline (E0) at 15 degC
optional: []
