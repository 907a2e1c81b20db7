"""The Rolling Spider model's parameters, declared once (unit, default, range, kind, source).

Sources: "RS data" is `../shared/data/rolling_spider/README.md` (published parameters of MIT's
RollingSpiderEdu toolbox and the Simulink Parrot Minidrone package, and the thrust stand).
The model README's table is generated from these declarations.

Mass budget: the published total 0.068 kg = frame 0.033 + battery 0.011 + 4 x motor 0.006. The
propellers need bodies of their own (they spin on hinge joints), so each propeller's assumed
0.0005 kg is taken out of its motor's published 0.006 kg: the total stays 0.068 kg.
"""

from __future__ import annotations

from drone.paramset import Param, ParamSet

_RS = "RS data"
# drone.calibration.power.fit over the provided real flights (RS data flights/, imported)
_FIT = "fit to the real flights (drone.calibration.power)"
_TURB = ("drone calibrate (drone.calibration.turbulence) on the 7 provided real flights: the "
         "angular acceleration the motor commands do not explain")

MODEL_PARAMS = ParamSet("model", flight_field="model_params", params=[
    # --- masses -------------------------------------------------------------------------------
    Param("mass_frame_kg", "kg", 0.033, 1e-4, 1.0, "published", _RS,
          "frame with electronics, camera and sonar (one rigid part)"),
    Param("mass_battery_kg", "kg", 0.011, 1e-4, 1.0, "published", _RS, "1S LiPo battery pack"),
    Param("mass_motor_kg", "kg", 0.0055, 1e-4, 1.0, "derived", "RS data 0.006 minus mass_prop_kg",
          "one motor without its propeller"),
    Param("mass_prop_kg", "kg", 0.0005, 1e-5, 0.1, "assumed", "2-blade 66 mm injection-moulded prop",
          "one propeller (its own body on a hinge joint)"),
    Param("mass_wheel_kg", "kg", 0.00465, 1e-4, 0.1, "published", _RS,
          "one removable wheel (only with wheels=True)"),
    # --- geometry (body frame origin = the published centre of gravity) ----------------------
    Param("rotor_x_m", "m", 0.04412, 0.01, 0.2, "published", _RS, "rotor hub |x| from the CoG"),
    Param("rotor_y_m", "m", 0.04412, 0.01, 0.2, "published", _RS, "rotor hub |y| from the CoG"),
    Param("rotor_z_m", "m", 0.015876, -0.05, 0.05, "published", _RS,
          "rotor plane height above the CoG"),
    Param("prop_radius_m", "m", 0.033, 0.005, 0.2, "published", _RS, "propeller radius"),
    Param("wheel_y_m", "m", 0.084, 0.02, 0.3, "assumed", "outside the propeller discs",
          "wheel centre |y| from the CoG (axle along y)"),
    Param("imu_z_m", "m", 0.004, -0.03, 0.03, "assumed", "IMU chip on the main board",
          "IMU height above the CoG (on the rotor axis of symmetry)"),
    # --- aerodynamics -------------------------------------------------------------------------
    Param("k_over_b_m", "m", 0.0024137, 0.0, 0.05, "published", _RS,
          "yaw drag torque per newton of thrust (k/b)"),
    Param("ground_effect_max_gain", "1", 1.3, 1.0, 2.0, "assumed",
          "Cheeseman & Bennett 1955 valid for z/R > ~0.5",
          "upper clip of the ground-effect thrust ratio T/T_inf"),
    Param("drag_xy_n_s_m", "N s/m", 0.014, 0.0, 1.0, "measured",
          "drone calibrate (drone.calibration.aero) on the 7 provided real flights: "
          "accelerometer x, y against the body velocity, 247 airborne 0.5 s windows, "
          "0.0140 +- 0.0006 N s/m (per flight 0.011..0.020); a quadratic or rotor-speed term "
          "improves nothing", "linear drag coefficient, horizontal world axes"),
    Param("drag_z_n_s_m", "N s/m", 0.03, 0.0, 1.0, "assumed", "larger area seen from below "
          "(the real flights cannot give it: drone.calibration.aero's docstring)",
          "linear drag coefficient, vertical world axis"),
    Param("rotor_turbulence", "1", 0.0108, 0.0, 0.2, "measured", _TURB,
          "each rotor's thrust fluctuation std, relative, from the turbulence of its inflow "
          "(drone.model.cycle.rotor_turbulence; 0: smooth inflow)"),
    Param("rotor_turbulence_tau_s", "s", 0.0503, 0.001, 10.0, "measured", _TURB,
          "correlation time of each rotor's thrust fluctuation"),
    # --- motors -------------------------------------------------------------------------------
    Param("motor_tau_s", "s", 0.0475, 0.001, 0.5, "measured",
          "drone.calibration.power.fit_motor_tau (output error) over the 7 provided real "
          "flights: median of 14 axes 0.0475 s (0.010-0.080; per flight 0.020-0.070); the "
          "earlier equation-error (ARX) fit read 0.11 s, the rotors' inflow turbulence taken "
          "for lag (model.rotor_turbulence)",
          "first-order time constant of rotor speed"),
    Param("command_min", "units", 10.0, 0.0, 500.0, "published", _RS,
          "lowest motor command when armed"),
    Param("command_max", "units", 500.0, 1.0, 500.0, "published", _RS, "highest motor command"),
    Param("motor_voltage_exponent", "1", 0.64, 0.0, 2.0, "measured", _FIT + ": hover windows",
          "steady rotor speed ~ (terminal voltage / table_voltage_v) ** this (1: a DC motor "
          "straight from the battery)"),
    *(Param(f"motor_eff_{i}", "1", e, 0.3, 1.5, "measured", _FIT + ": hover windows, the "
            "mean over 6 flights",
            f"motor {i}'s thrust per thrust-table thrust at the same command and voltage "
            "(this airframe: motor, propeller, CoG offset)") for i, e in
      enumerate((0.8933, 0.9715, 0.8901, 1.0161), start=1)),
    # --- battery ------------------------------------------------------------------------------
    Param("battery_capacity_ah", "A h", 0.403, 0.01, 10.0, "measured",
          _FIT + ": airborne drain of 6 flights along the typical curve (the pack's label: "
          "550 mAh)", "charge of a full battery"),
    Param("battery_v_full", "V", 4.2, 3.0, 5.0, "assumed", "LiPo chemistry",
          "open-circuit voltage at 100 % charge"),
    Param("battery_v_nominal", "V", 3.7, 3.0, 5.0, "assumed", "LiPo chemistry",
          "terminal voltage at which hover_command is stated"),
    Param("battery_v_empty", "V", 3.3, 2.5, 4.0, "assumed", "LiPo chemistry",
          "open-circuit voltage at 0 % charge"),
    Param("battery_r_ohm", "ohm", 0.0512, 0.0, 1.0, "measured",
          _FIT + ": sag at spin-up of 6 flights (TFG 0.038-0.050, RSE example 0.090)",
          "series internal resistance (the sag that steps with the current, I * R)"),
    Param("battery_rp_ohm", "ohm", 0.0237, 0.0, 1.0, "measured", _FIT + ": airborne traces",
          "polarization resistance (the sag that builds up under a steady current, I * R_p)"),
    Param("battery_tau_p_s", "s", 4.0, 0.01, 1000.0, "measured", _FIT + ": airborne traces",
          "polarization time constant"),
    Param("table_voltage_v", "V", 3.7, 3.0, 5.0, "assumed", "stand voltage not recorded",
          "terminal voltage the thrust table represents"),
    Param("hover_current_a", "A", 3.7, 0.1, 30.0, "derived",
          "0.9 x 0.55 A h / 8 min of flight (RS data)", "total battery current while hovering"),
    Param("electronics_current_a", "A", 0.15, 0.0, 2.0, "assumed", "ARM board, sensors, camera",
          "current drawn with the motors stopped"),
    # --- scene --------------------------------------------------------------------------------
    Param("platform_half_m", "m", 0.1, 0.05, 1.0, "assumed", "scene",
          "half side of the square takeoff platform"),
    Param("platform_height_m", "m", 0.005, 0.002, 0.5, "assumed", "scene: a takeoff pad",
          "height of the takeoff platform's top above the floor (the sonar sees it: a thin pad "
          "keeps the altitude reference within 5 mm on and off it)"),
    Param("platform_tilt_rad", "rad", 0.0, 0.0, 0.6, "assumed", "scene",
          "tilt of the takeoff platform about x (a sloped takeoff surface, for the level rule)"),
])
