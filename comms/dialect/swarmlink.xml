<?xml version="1.0"?>
<!-- swarmlink project dialect: common.xml plus the simulation's own messages.
     Regenerate the Python module with `make dialect` (comms/dialect/generate.py). -->
<mavlink>
  <include>common.xml</include>
  <version>1</version>
  <dialect>0</dialect>
  <messages>
    <message id="52500" name="SWARM_TRUTH">
      <description>Simulation ground truth of one vehicle (ENU local tangent plane, SI units, double precision). Read only by the channel model, the recorder and metrics; never by onboard software.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time.</field>
      <field type="double" name="x_m" units="m">East position.</field>
      <field type="double" name="y_m" units="m">North position.</field>
      <field type="double" name="z_m" units="m">Height above home.</field>
      <field type="double" name="heading_rad" units="rad">Heading, from East counter-clockwise.</field>
      <field type="double" name="speed_mps" units="m/s">Ground speed.</field>
      <field type="double" name="turn_rate_rps" units="rad/s">Turn rate, counter-clockwise positive.</field>
      <field type="uint8_t" name="sysid">System id of the vehicle.</field>
      <field type="uint8_t" name="control_mode">0: mobility model, 1: hold, 2: velocity or acceleration setpoint.</field>
      <field type="uint8_t" name="plate_count">Number of antenna plates (one SWARM_PLATE_TRUTH each).</field>
      <field type="uint8_t" name="gps_fix">1 if the GPS had a fix this tick, 0 if denied.</field>
      <extensions/>
      <field type="double" name="drag_per_s" units="1/s">A dynamics vehicle's drag K over the last step (v' = -K v + a); 0 for a kinematic vehicle.</field>
      <field type="double" name="accel_east_mps2" units="m/s/s">A dynamics vehicle's acceleration a flown over the last step, east; 0 for a kinematic vehicle.</field>
      <field type="double" name="accel_north_mps2" units="m/s/s">The same, north.</field>
    </message>
    <message id="52501" name="SWARM_PLATE_TRUTH">
      <description>True world-frame boresight heading of one antenna plate.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time.</field>
      <field type="double" name="heading_rad" units="rad">World-frame boresight heading, from East counter-clockwise.</field>
      <field type="double" name="plate_rate_rps" units="rad/s">Plate rate relative to the body, counter-clockwise positive.</field>
      <field type="uint8_t" name="sysid">System id of the vehicle.</field>
      <field type="uint8_t" name="plate_id">Plate (gimbal device) id, 1-based.</field>
      <field type="uint8_t" name="peer_sysid">The neighbour this antenna serves.</field>
    </message>
    <message id="52502" name="LINK_RSSI">
      <description>Received signal strength of one directional link at the receiver, reported by the channel model.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time.</field>
      <field type="float" name="rssi_dbm" units="dBm">Received signal strength.</field>
      <field type="uint8_t" name="peer_sysid">Transmitting neighbour.</field>
      <field type="uint8_t" name="antenna_id">Receiving antenna (plate id, 1-based).</field>
      <field type="uint8_t" name="delivered">Frames from this neighbour delivered this tick.</field>
      <field type="uint8_t" name="dropped">Frames from this neighbour dropped this tick.</field>
    </message>
    <message id="52503" name="SWARM_ESTIMATE">
      <description>An onboard estimate of one vehicle's state (ENU local tangent plane), published by the observing UAV's companion computer on its onboard key. target_sysid equal to the sender: its own state.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time of the estimated state (a relayed measurement arrives one tick late, so a neighbour estimate refers to the previous tick).</field>
      <field type="float" name="x_m" units="m">East position.</field>
      <field type="float" name="y_m" units="m">North position.</field>
      <field type="float" name="heading_rad" units="rad">Heading, from East counter-clockwise.</field>
      <field type="float" name="speed_mps" units="m/s">Estimated speed of the maneuver flown.</field>
      <field type="float" name="turn_rate_rps" units="rad/s">Estimated turn rate, counter-clockwise positive.</field>
      <field type="float[6]" name="covariance">Upper triangle of the (x, y, heading) covariance, row-major: xx, xy, xh, yy, yh, hh.</field>
      <field type="float" name="gps_x_m" units="m">The GPS position measurement used this step (east), NaN if none.</field>
      <field type="float" name="gps_y_m" units="m">The GPS position measurement used this step (north), NaN if none.</field>
      <field type="float" name="switch_probability">Posterior weight of the maneuver-switch branch this step (0 for the own state).</field>
      <field type="uint8_t" name="target_sysid">The vehicle whose state this is.</field>
      <field type="uint8_t" name="estimator">0: own state, 1: GPS, 2: RSSI only, 3: fusion.</field>
      <field type="uint8_t" name="flags">Bit 0: a GPS measurement was used; bit 1: an RSSI measurement was used.</field>
    </message>
    <message id="52504" name="SWARM_INTENTION">
      <description>Online estimate of a neighbour's maneuver distribution (smooth-turn model): uniform speed, normal curvature, exponential holding time.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time.</field>
      <field type="float" name="speed_mean_mps" units="m/s">Mean speed.</field>
      <field type="float" name="speed_var">Speed variance (m^2/s^2).</field>
      <field type="float" name="curvature_mean_per_m" units="1/m">Mean curvature.</field>
      <field type="float" name="curvature_var">Curvature variance (1/m^2).</field>
      <field type="float" name="mean_hold_s" units="s">Mean holding time between maneuver switches.</field>
      <field type="uint16_t" name="segments">Completed maneuver segments behind the estimate.</field>
      <field type="uint8_t" name="target_sysid">The neighbour.</field>
    </message>
    <message id="52505" name="SWARM_LEARNED_MODEL">
      <description>The RSSI model a companion has learned for its antenna towards one neighbour (own side's environment: gains and the shift of the best heading from the line of sight).</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time.</field>
      <field type="float" name="gain_max_dbi" units="dBi">Learned main-lobe gain.</field>
      <field type="float" name="gain_min_dbi" units="dBi">Learned minimum gain.</field>
      <field type="float" name="shift_deg" units="deg">Learned shift of the optimum, clockwise like the scenario's environment.shift_deg.</field>
      <field type="uint8_t" name="peer_sysid">The neighbour the antenna points at.</field>
      <field type="uint8_t" name="converged">1 once the fit has converged.</field>
      <extensions/>
      <field type="float" name="shift_sd_deg" units="deg">The shift's standard deviation (the larger of the Gauss-Newton and the block-sandwich estimates).</field>
      <field type="uint8_t" name="at_bound">1 if the shift or the pattern's depth sits on the fit's box (never converged then).</field>
    </message>
    <message id="52506" name="LINK_REMOTE_RSSI">
      <description>Remote RSSI, as a telemetry radio reports it (RADIO_STATUS.remrssi, per neighbour and in dBm): the signal strength at which a neighbour received this vehicle's transmission, returned by the neighbour's radio over the reverse link. Reported by the channel model to the transmitter, on a tick when the reverse link delivered a frame.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time of the measurement.</field>
      <field type="float" name="rssi_dbm" units="dBm">Signal strength at the neighbour's receiver.</field>
      <field type="uint8_t" name="peer_sysid">The neighbour that received.</field>
      <field type="uint8_t" name="antenna_id">This vehicle's transmitting antenna (plate id, 1-based).</field>
    </message>
    <message id="52507" name="SWARM_GAME">
      <description>The policy a companion learned for a differential game (docs/models.md 9) and the reference it is checked against: the value matrix P of one axis's state (p_evader - p_pursuer, v_pursuer, v_evader), upper triangle row by row.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time.</field>
      <field type="uint32_t" name="intervals">Simulated intervals the learning cost (all iterations).</field>
      <field type="float" name="relative_error">max |P_learned - P_reference| / max |P_reference|.</field>
      <field type="float[6]" name="learned">Learned P, upper triangle.</field>
      <field type="float[6]" name="reference">The expected-value reference P, upper triangle.</field>
      <field type="float[3]" name="gain">This player's gain K (its acceleration per axis is -K x).</field>
      <field type="uint16_t" name="iterations">Policy iterations.</field>
      <field type="uint16_t" name="points">Parameter points per interval (MPCM).</field>
      <field type="uint8_t" name="opponent_sysid">The other player.</field>
      <field type="uint8_t" name="role">0: pursuer (minimises), 1: evader (maximises).</field>
      <field type="uint8_t" name="converged">1 if the iteration converged.</field>
    </message>
  </messages>
</mavlink>
