# thermid channel map for the Chevrolet Volt Gen II (2016-2019).
#
# canonical value = DBC physical value * scale + offset
#
# Two DBCs, one per bus, because the buses differ in id width and id semantics:
#   hs: HS-CAN, 500 kbit/s, 11-bit ids, looked up directly (id_mask null).
#   sw: GMLAN single wire, 33.3 kbit/s, 29-bit ids. The wire id is
#       priority<<26 | PID<<13 | source; the DBC frame id holds PID<<13, so decode
#       messages by can_id & id_mask.
# Both buses go into one Vector log per day (file channel 1 = hs, 2 = sw, see
# testday.yaml can_channels). Where two buses carry a channel, `preferred` names the
# bus the pipeline should use and `sources` lists the preferred source first.
schema_version: 1
vehicle_model: volt_gen2

buses:
  hs:
    dbc: volt_gen2_hs.dbc
    id_mask: null
    extended_ids: false
    bitrate_bit_s: 500000
  sw:
    dbc: volt_gen2_sw.dbc
    id_mask: 0x03FFE000
    extended_ids: true
    bitrate_bit_s: 33333

# Transmission parameters used by the testbench writer. period_s is the nominal
# cycle time [s]; single-wire messages also carry the GMLAN priority (0..7) and the
# source address (sending node) that make up the wire id.
messages:
  hs:
    ECMEngineStatus: {period_s: 0.1}
    BECMBatteryVoltageCurrent: {period_s: 0.1}
    Battery_temp: {period_s: 1.0}
    ECMVehicleSpeed: {period_s: 0.1}
    ECMEngineCoolantTemp: {period_s: 1.0}
    TID_CatalystTemp: {period_s: 1.0}
    TID_HeaterCoreInletTemp: {period_s: 1.0}
    TID_SupplyAirTemp: {period_s: 1.0}
    TID_VentMode: {period_s: 1.0}
    TID_BatterySOC: {period_s: 1.0}
    TID_FuelRate: {period_s: 0.1}
  sw:
    Vehicle_Speed_Information: {period_s: 0.5, priority: 2, source: 0x40}
    Climate_Control_Status_LS: {period_s: 1.0, priority: 4, source: 0x99}
    Engine_Information_1_LS: {period_s: 0.5, priority: 2, source: 0x11}
    Analog_Values_Slow_LS: {period_s: 1.0, priority: 5, source: 0x11}
    Rear_Window_Defog_Inhibit: {period_s: 1.0, priority: 5, source: 0x99}
    Outside_Air_Temperature_LS: {period_s: 1.0, priority: 5, source: 0x40}
    Alarm_2_Request_LS: {period_s: 1.0, priority: 5, source: 0x40}
    Coolant_Heater_Status_LS: {period_s: 1.0, priority: 4, source: 0x63}
    Fuel_Information: {period_s: 1.0, priority: 5, source: 0x11}
    Climate_Control_Basic_Status_LS: {period_s: 1.0, priority: 4, source: 0x99}

channels:
  ambient_temp_degC:
    preferred: sw
    sources:
      - {bus: sw, message: Outside_Air_Temperature_LS, signal: OtsAirTmp, scale: 1.0, offset: 0.0}
  can_cabin_air_temp_degC:
    preferred: sw
    sources:
      - {bus: sw, message: Alarm_2_Request_LS, signal: EstBulkIntAirTmp, scale: 1.0, offset: 0.0}
  can_solar_W_m2:
    preferred: sw
    sources:
      - {bus: sw, message: Rear_Window_Defog_Inhibit, signal: IPSnsrRwSolrInt, scale: 1.0, offset: 0.0}
  blower_pct:
    preferred: sw
    sources:
      - {bus: sw, message: Climate_Control_Basic_Status_LS, signal: ClmCntFrBlwFnSp, scale: 1.0, offset: 0.0}
  heater_power_W:
    preferred: sw
    sources:
      - {bus: sw, message: Coolant_Heater_Status_LS, signal: ClntHtrElecPwr, scale: 1000.0, offset: 0.0}
  compressor_power_W:
    preferred: sw
    sources:
      - {bus: sw, message: Climate_Control_Status_LS, signal: ClmCntCmpPwrUsdClc, scale: 1000.0, offset: 0.0}
  coolant_temp_degC:
    preferred: hs
    sources:
      - {bus: hs, message: ECMEngineCoolantTemp, signal: EngineCoolantTemp, scale: 1.0, offset: 0.0}
      - {bus: sw, message: Analog_Values_Slow_LS, signal: EngCltTmp, scale: 1.0, offset: 0.0}
  engine_speed_rpm:
    preferred: hs
    sources:
      - {bus: hs, message: ECMEngineStatus, signal: EngineRPM, scale: 1.0, offset: 0.0}
      - {bus: sw, message: Engine_Information_1_LS, signal: EngSpd, scale: 1.0, offset: 0.0}
  vehicle_speed_m_s:
    preferred: hs
    sources:
      # 1 mph = 0.44704 m/s exactly; 1 km/h = 1/3.6 m/s
      - {bus: hs, message: ECMVehicleSpeed, signal: VehicleSpeed, scale: 0.44704, offset: 0.0}
      - {bus: sw, message: Vehicle_Speed_Information, signal: VehSpdAvgDrvn, scale: 0.2777777777777778, offset: 0.0}
  fuel_rate_kg_s:
    preferred: hs
    sources:
      - {bus: hs, message: TID_FuelRate, signal: FuelMassRate, scale: 1.0, offset: 0.0}
  hv_battery_voltage_V:
    preferred: hs
    sources:
      - {bus: hs, message: BECMBatteryVoltageCurrent, signal: HVBatteryVoltage, scale: 1.0, offset: 0.0}
  hv_battery_current_A:
    preferred: hs
    sources:
      - {bus: hs, message: BECMBatteryVoltageCurrent, signal: HVBatteryCurrent, scale: 1.0, offset: 0.0}
  hv_battery_temp_degC:
    preferred: hs
    sources:
      # the writer sends the same value in all nine module temperatures (also_writes);
      # the pipeline reads Temp_A
      - {bus: hs, message: Battery_temp, signal: Temp_A, scale: 1.0, offset: 0.0,
         also_writes: [Temp_B, Temp_C, Temp_D, Temp_E, Temp_F, Temp_G, Temp_H, Temp_I]}
  soc_frac:
    preferred: hs
    sources:
      - {bus: hs, message: TID_BatterySOC, signal: HVBatterySOC, scale: 0.01, offset: 0.0}
  catalyst_temp_degC:
    preferred: hs
    sources:
      - {bus: hs, message: TID_CatalystTemp, signal: CatalystTemp, scale: 1.0, offset: 0.0}
  heater_core_inlet_temp_degC:
    preferred: hs
    sources:
      - {bus: hs, message: TID_HeaterCoreInletTemp, signal: HtrCoreInletClntTemp, scale: 1.0, offset: 0.0}
  supply_air_temp_degC:
    preferred: hs
    sources:
      - {bus: hs, message: TID_SupplyAirTemp, signal: SupplyAirTemp, scale: 1.0, offset: 0.0}
  vent_mode:
    preferred: hs
    sources:
      - {bus: hs, message: TID_VentMode, signal: VentMode, scale: 1.0, offset: 0.0}

# Signals derived by the vehicle from a canonical channel rather than carrying it.
# FlInjRlCt is the rolling count of injected fuel volume [L]; it wraps at 2 L
# (raw 65536). The writer integrates fuel_rate_kg_s / density from the day start.
counters:
  FlInjRlCt:
    bus: sw
    message: Fuel_Information
    signal: FlInjRlCt
    from_channel: fuel_rate_kg_s
    kind: rolling_integral
    density_kg_m3: 745.0
    unit_m3: 0.001
    wrap: 2.0
