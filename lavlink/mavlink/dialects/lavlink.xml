<?xml version="1.0"?>
<!--
  The lavlink dialect: common.xml plus the three messages the lavlink bridge exchanges with a
  ground station. Message ids 43000-43002 sit in a block that no dialect shipped with pymavlink
  uses (checked against pymavlink's `all` dialect); 43003-43099 are kept for later lavlink messages.
  A peer without this dialect sees these frames as BAD_DATA (CRC) and routers still forward them.
-->
<mavlink>
  <include>common.xml</include>
  <version>3</version>
  <dialect>0</dialect>
  <enums>
    <enum name="LAV_THREAT_ACTION">
      <description>What a LAV_THREAT message does to the bridge's threat table.</description>
      <entry value="0" name="LAV_THREAT_ACTION_ADD_OR_UPDATE">
        <description>Insert the threat, or replace the one with the same threat_id.</description>
      </entry>
      <entry value="1" name="LAV_THREAT_ACTION_REMOVE">
        <description>Remove the threat with this threat_id (unknown ids are ignored).</description>
      </entry>
      <entry value="2" name="LAV_THREAT_ACTION_CLEAR_ALL">
        <description>Remove every threat this sender (system id) reported; the other fields are ignored.</description>
      </entry>
    </enum>
    <enum name="LAV_PLAN_STATE">
      <description>State of the bridge's planner, reported in LAV_PLAN_STATUS.</description>
      <entry value="0" name="LAV_PLAN_STATE_IDLE">
        <description>No target yet, nothing to plan.</description>
      </entry>
      <entry value="1" name="LAV_PLAN_STATE_PLANNING">
        <description>A planning cycle is running.</description>
      </entry>
      <entry value="2" name="LAV_PLAN_STATE_UPLOADING">
        <description>A plan is being uploaded to the autopilot.</description>
      </entry>
      <entry value="3" name="LAV_PLAN_STATE_ACTIVE">
        <description>The latest plan was accepted by the autopilot and is being flown.</description>
      </entry>
      <entry value="4" name="LAV_PLAN_STATE_INFEASIBLE">
        <description>No feasible path was found; the previous plan stays in force.</description>
      </entry>
      <entry value="5" name="LAV_PLAN_STATE_ERROR">
        <description>Planning or upload failed; the previous plan stays in force.</description>
      </entry>
      <entry value="6" name="LAV_PLAN_STATE_HOLDING">
        <description>An upload failed where the vehicle could have flown something unsafe next (a partial mission written in place, or a plan in force that no longer clears the threats): the bridge put the vehicle in its hold mode (ArduPlane LOITER, PX4 AUTO.LOITER) and keeps trying; the first upload that gets through resumes AUTO.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="43000" name="LAV_THREAT">
      <description>A threat (a no-go disc, possibly moving) for the planner, sent by a ground station.</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp (UNIX epoch) of the observation.</field>
      <field type="uint32_t" name="threat_id">Threat identifier, unique per sender.</field>
      <field type="uint8_t" name="action" enum="LAV_THREAT_ACTION">What to do with this threat.</field>
      <field type="int32_t" name="lat" units="degE7">Latitude of the threat centre.</field>
      <field type="int32_t" name="lon" units="degE7">Longitude of the threat centre.</field>
      <field type="float" name="radius" units="m">Radius of the threat disc.</field>
      <field type="float" name="degree">Threat degree (severity weight, dimensionless).</field>
      <field type="float" name="vel_north" units="m/s">Velocity of the threat centre, north.</field>
      <field type="float" name="vel_east" units="m/s">Velocity of the threat centre, east.</field>
    </message>
    <message id="43001" name="LAV_TARGET">
      <description>The target the vehicle must reach and loiter at.</description>
      <field type="int32_t" name="lat" units="degE7">Latitude of the target.</field>
      <field type="int32_t" name="lon" units="degE7">Longitude of the target.</field>
      <field type="float" name="alt" units="m">Altitude above home.</field>
      <field type="float" name="loiter_radius" units="m">Loiter radius at the target.</field>
    </message>
    <message id="43002" name="LAV_PLAN_STATUS">
      <description>Sent by the bridge after every planning cycle.</description>
      <field type="uint32_t" name="replan_count">Number of planning cycles since start.</field>
      <field type="uint8_t" name="state" enum="LAV_PLAN_STATE">Planner state.</field>
      <field type="float" name="cost">Cost of the current plan (NaN if none).</field>
      <field type="float" name="planning_ms" units="ms">Duration of the last planning cycle.</field>
      <field type="uint16_t" name="items">Number of mission items of the current plan.</field>
      <field type="uint8_t" name="feasible">1 if the current plan avoids every threat, else 0.</field>
      <extensions/>
      <field type="float" name="lower_bound">The cycle's certificate: (1 - k) times the shortest threat-free path length, a lower bound on the cost of every feasible path (NaN if no threat-free path exists).</field>
      <field type="float" name="gap_to_bound_pct" units="%">How far the plan's cost lies above the lower bound (NaN without a bound).</field>
      <field type="uint8_t" name="free_path_exists">1 if a threat-free path exists; with feasible = 0 the planner missed it.</field>
    </message>
  </messages>
</mavlink>
