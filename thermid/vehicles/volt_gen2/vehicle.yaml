# Chevrolet Volt Gen II (2016-2019), the thesis's test vehicle: a plug-in hybrid with an
# engine coolant loop, a separate electric-heater coolant loop (§3.4), a heater core
# (eps-NTU, §3.6), a catalyst and a traction battery. Units in every field name.
schema_version: 1
name: volt_gen2
description: Chevrolet Volt Gen II (2016-2019), thesis test vehicle
powertrain: phev

cabin:
  # Table 2.1. The shell area 6.82 m^2 = roof 2.04 + front 1.0 + right & left walls 1.88
  # + rear 1.19 + right & left windows 0.71: the side entries are the sum of both sides,
  # so each side wall is 0.94 m^2 and each side window 0.355 m^2; windshields separate.
  air_volume_m3: 2.6          # engineering estimate (not in the thesis): compact-sedan cabin air
  shell_area_m2: 6.82
  interior_mass_area_m2: 8.31
  surfaces:
    - {name: roof, area_m2: 2.04, tilt_deg: 0.0, azimuth_offset_deg: 0.0, glass: false}
    - {name: front_wall, area_m2: 1.0, tilt_deg: 90.0, azimuth_offset_deg: 0.0, glass: false}
    - {name: right_wall, area_m2: 0.94, tilt_deg: 90.0, azimuth_offset_deg: 90.0, glass: false}
    - {name: left_wall, area_m2: 0.94, tilt_deg: 90.0, azimuth_offset_deg: 270.0, glass: false}
    - {name: rear_wall, area_m2: 1.19, tilt_deg: 90.0, azimuth_offset_deg: 180.0, glass: false}
    - {name: front_windshield, area_m2: 1.26, tilt_deg: 26.94, azimuth_offset_deg: 0.0, glass: true}
    - {name: rear_windshield, area_m2: 1.0, tilt_deg: 16.37, azimuth_offset_deg: 180.0, glass: true}
    - {name: right_window, area_m2: 0.355, tilt_deg: 90.0, azimuth_offset_deg: 90.0, glass: true}
    - {name: left_window, area_m2: 0.355, tilt_deg: 90.0, azimuth_offset_deg: 270.0, glass: true}

nodes:
  engine_coolant: true
  heater_loop: true
  catalyst: true
  battery: true

heaters:
  - {kind: coolant_heater_core, ua_W_K: 250.0}
  - {kind: electric_coolant_heater, max_power_W: 6000.0, power_channel: heater_power_W}

blower:
  # plausible shape of the flow-bench curve of Fig. 4.2: face vents ~0.11 m^3/s at setting
  # 8, defrost 18 % lower, engine on +4 % (blower supply 14 V instead of 12.6 V)
  flow: curve
  fan_settings: [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
  flows_m3_s:
    defrost/engine_off: [0.0, 0.015402, 0.027762, 0.039186, 0.050042, 0.060493, 0.070633, 0.080522, 0.0902]
    defrost/engine_on: [0.0, 0.016018, 0.028873, 0.040754, 0.052043, 0.062913, 0.073458, 0.083743, 0.093808]
    face/engine_off: [0.0, 0.018783, 0.033856, 0.047788, 0.061026, 0.073772, 0.086138, 0.098197, 0.11]
    face/engine_on: [0.0, 0.019534, 0.035211, 0.0497, 0.063467, 0.076723, 0.089584, 0.102125, 0.1144]

loads:
  auxiliary_W: 400.0   # §3.2.5
  occupant_W: 105.0    # ASHRAE seated occupant: 35 W sensible + 70 W latent

# priors (value, bounds) of the cabin network, Table 4.1 starting values
parameters:
  C_i: {value: 3.0e4, min: 1.0e3, max: 2.0e6}
  C_m: {value: 8.0e4, min: 1.0e3, max: 1.0e7}
  C_w: {value: 6.0e4, min: 1.0e3, max: 1.0e7}
  UA_im: {value: 60.0, min: 1.0, max: 2000.0}
  UA_iw: {value: 40.0, min: 1.0, max: 2000.0}
  UA_ew: {value: 50.0, min: 1.0, max: 2000.0}

channels:
  can_map: channels.yaml      # HS-CAN + GMLAN single wire, DBCs volt_gen2_hs.dbc, volt_gen2_sw.dbc
  mappings: []
  extra:                      # weather station, EasyLog cabin loggers, thermocouples
    - weather_air_temp_degC
    - ghi_W_m2
    - cabin_air_temp_degC
    - supply_air_temp_degC
    - heater_core_inlet_temp_degC
    - coolant_temp_degC
    - catalyst_temp_degC

# Road load and powertrain (thermid.sim.powertrain.VehicleParams). Published: GM / EPA data
# for the 2016-2019 Volt; typical: values of this vehicle class where nothing is published.
powertrain_parameters:
  test_mass_kg: 1755.0                    # curb 1,607 kg + driver and test equipment ~148 kg (EPA 3,875 lb class)
  curb_mass_kg: 1607.0                    # published (3,543 lb)
  rotating_mass_factor: 1.03              # typical: wheels, tyres and motors
  drag_coefficient: 0.28                  # published
  frontal_area_m2: 2.2                    # typical compact sedan (not published)
  air_density_kg_m3: 1.2                  # air at ~20 degC
  rolling_resistance_coeff: 0.0083        # typical low-rolling-resistance 215/55R17
  rolling_resistance_speed_coeff_s_m: 4.0e-5  # typical: +0.0011 at 100 km/h
  wheel_radius_m: 0.334                   # 215/55R17 rolling radius
  drivetrain_efficiency: 0.90             # typical: gearset and final drive
  motor_inverter_efficiency: 0.90         # typical: cycle average, either direction
  regen_fraction: 0.6                     # typical share of braking regenerated
  max_regen_power_W: 60000.0              # typical regenerative limit at the battery
  battery_capacity_kWh: 18.4              # published
  battery_nominal_voltage_V: 350.0        # 96 cells in series
  soc_min: 0.15                           # usable window ~14 kWh
  soc_max: 0.91                           # the thesis starts its MTUDC trips at 91 % (§5.1.1)
  aux_power_W: 300.0                      # 12 V accessories (controllers, lights, pumps)
  engine_max_power_W: 75000.0             # published: 1.5 L Atkinson, 101 hp
  engine_displacement_L: 1.5              # published
  idle_fuel_flow_kg_s: 1.2e-4             # typical warm 1.5 L at zero output (~0.58 L/h)
  fuel_lhv_J_kg: 43420000.0               # thesis nomenclature Q_LHV = 43,420 kJ/kg
  fuel_density_kg_L: 0.745                # E0-E10 pump fuel at ~15 degC
