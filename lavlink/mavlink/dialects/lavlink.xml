<?xml version="1.0"?>
<!--
  The lavlink dialect: common.xml plus the messages the lavlink bridge exchanges with ground stations
  and operator tools. Message ids 43000-43099 sit in a block that no dialect shipped with pymavlink
  uses (checked against pymavlink's `all` dialect): 43000-43002 are the threat, target and plan status,
  43003-43012 the operator's side (answers to commands, the threat picture and the bridge's status
  on request, one LAV_VEHICLE_STATUS per vehicle of a fleet, each vehicle's route on request);
  43020-43022 zones (polygon no-fly zones and the operating area, and the zone picture on request);
  the rest of 43013-43099 is kept for later lavlink messages. Version 4 added the fleet: LAV_TARGET.vehicle, LAV_PLAN_STATUS.vehicle and its
  separation certificate, LAV_STATUS.vehicles_sent, LAV_VEHICLE_STATUS, LAV_PLAN_REQUEST/POINT (all extensions or new:
  version-3 peers still parse every frame), and the zones.
  A peer without this dialect sees these frames as BAD_DATA (CRC) and routers still forward them.

  The operator's side, in short (lavlink/bridge/desk.py answers, lavlink/operator/ asks):
  - every LAV_THREAT and LAV_TARGET that reaches the bridge's world thread (its signature checked,
    within the rate limit) is answered at once with LAV_ACK (accepted, or rejected with a reason), and,
    once accepted, with one LAV_CYCLE: the planning cycle the change led to (whether the vehicle
    ACCEPTED the new plan), or why no cycle followed. Frames that fail the signature check are never
    answered: an answer would tell a forger what the bridge holds.
  - LAV_THREAT_LIST_REQUEST is answered with LAV_THREAT_ITEMs (the threat picture);
    LAV_STATUS_REQUEST with LAV_STATUS, then LAV_CYCLEs (the recent cycles) and LAV_COUNTERs
    (rejection, drop and signing counters).
  - Answers are addressed (target_system/target_component) to the requester and carry its
    correlation: the answered frame's message id, sequence number and threat_id for commands, the
    request_id for requests. Over UDP they may be lost: a requester asks again (every request is
    idempotent; re-sending a command re-applies the same change, which changes nothing).
-->
<mavlink>
  <include>common.xml</include>
  <version>4</version>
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
      <entry value="3" name="LAV_THREAT_ACTION_MOVE">
        <description>Move the threat with this threat_id (reported by this sender) to lat/lon, keeping its radius, degree, velocity and expiry; the other fields are ignored. An unknown threat_id is rejected (LAV_REASON_UNKNOWN_THREAT).</description>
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
        <description>The bridge put the vehicle in its hold mode (ArduPlane LOITER, PX4 AUTO.LOITER) and keeps trying: an upload failed where the vehicle could have flown something unsafe next (a partial mission written in place, or a plan in force that no longer clears the threats), or the plan was ACCEPTED but its current item could not be set. The first upload that gets through resumes AUTO.</description>
      </entry>
    </enum>
    <enum name="LAV_RESULT">
      <description>What the bridge did with a command (LAV_ACK.result).</description>
      <entry value="0" name="LAV_RESULT_ACCEPTED">
        <description>The command was valid and applied to the threat picture or the target (it may have changed nothing: LAV_ACK.changed).</description>
      </entry>
      <entry value="1" name="LAV_RESULT_REJECTED">
        <description>The command was refused and changed nothing; LAV_ACK.reason says why.</description>
      </entry>
    </enum>
    <enum name="LAV_REASON">
      <description>Why a command was rejected (LAV_ACK.reason).</description>
      <entry value="0" name="LAV_REASON_NONE">
        <description>Not rejected.</description>
      </entry>
      <entry value="1" name="LAV_REASON_SOURCE_NOT_ALLOWED">
        <description>The sender's system id is not in the bridge's security.sources allow-list.</description>
      </entry>
      <entry value="2" name="LAV_REASON_POSITION">
        <description>Latitude or longitude not integer degE7 or out of range.</description>
      </entry>
      <entry value="3" name="LAV_REASON_NOT_FINITE">
        <description>A field is NaN or infinite.</description>
      </entry>
      <entry value="4" name="LAV_REASON_RADIUS">
        <description>Radius not in (0, threats.max_radius_m], or a loiter radius out of range.</description>
      </entry>
      <entry value="5" name="LAV_REASON_DEGREE">
        <description>Threat degree not in (0, threats.max_degree].</description>
      </entry>
      <entry value="6" name="LAV_REASON_SPEED">
        <description>Threat speed above threats.max_speed_mps.</description>
      </entry>
      <entry value="7" name="LAV_REASON_TOO_MANY">
        <description>The bridge already holds threats.max_count threats.</description>
      </entry>
      <entry value="8" name="LAV_REASON_ACTION">
        <description>Unknown LAV_THREAT action.</description>
      </entry>
      <entry value="9" name="LAV_REASON_ALTITUDE">
        <description>Target altitude not in (0, 20000] m.</description>
      </entry>
      <entry value="10" name="LAV_REASON_TTL">
        <description>ttl negative, not finite, or longer than the bridge allows.</description>
      </entry>
      <entry value="11" name="LAV_REASON_UNKNOWN_THREAT">
        <description>LAV_THREAT_ACTION_MOVE of a threat_id this sender never reported (or that expired).</description>
      </entry>
      <entry value="12" name="LAV_REASON_AREA">
        <description>The position lies farther from home than the bridge plans (limits.area_km); LAV_ACK.detail gives the distance.</description>
      </entry>
      <entry value="255" name="LAV_REASON_OTHER">
        <description>Another reason; LAV_ACK.text names it.</description>
      </entry>
    </enum>
    <enum name="LAV_CYCLE_KIND">
      <description>What a LAV_CYCLE reports.</description>
      <entry value="0" name="LAV_CYCLE_KIND_CYCLE">
        <description>A planning cycle that ended (state, upload, on_vehicle say how).</description>
      </entry>
      <entry value="1" name="LAV_CYCLE_KIND_NO_REPLAN">
        <description>The command changed nothing the planner acts on (nothing changed, or the change is far from the route): the plan in force stays; no cycle follows.</description>
      </entry>
      <entry value="2" name="LAV_CYCLE_KIND_NOT_READY">
        <description>The bridge cannot plan yet (no vehicle heartbeat, home position or target): the change is held and planned for once it can.</description>
      </entry>
      <entry value="3" name="LAV_CYCLE_KIND_NO_RESULT">
        <description>No cycle carrying the change ended within the bridge's wait (desk.report_wait_s); the change is still in force.</description>
      </entry>
    </enum>
    <enum name="LAV_THREAT_SOURCE">
      <description>Where a threat of the bridge's picture came from (LAV_THREAT_ITEM.source).</description>
      <entry value="0" name="LAV_THREAT_SOURCE_LAV">
        <description>A LAV_THREAT from system source_system.</description>
      </entry>
      <entry value="1" name="LAV_THREAT_SOURCE_ADSB">
        <description>An ADSB_VEHICLE track (threat_id is the ICAO address).</description>
      </entry>
      <entry value="2" name="LAV_THREAT_SOURCE_FENCE">
        <description>An exclusion circle of the vehicle's geofence (threat_id is its fence item seq).</description>
      </entry>
    </enum>
    <enum name="LAV_TARGET_ORIGIN">
      <description>Where the bridge's target came from (LAV_STATUS.target_origin).</description>
      <entry value="0" name="LAV_TARGET_ORIGIN_UNKNOWN">
        <description>Not said (no target, or a bridge that does not report it).</description>
      </entry>
      <entry value="1" name="LAV_TARGET_ORIGIN_COMMAND_LINE">
        <description>The bridge's --target: it wins over the target saved by the last run.</description>
      </entry>
      <entry value="2" name="LAV_TARGET_ORIGIN_CONFIG">
        <description>The [target] table of the bridge's config file.</description>
      </entry>
      <entry value="3" name="LAV_TARGET_ORIGIN_RESTORED">
        <description>The target the last run had, restored from the bridge's state file (world.json).</description>
      </entry>
      <entry value="4" name="LAV_TARGET_ORIGIN_OPERATOR">
        <description>A LAV_TARGET received since the bridge started.</description>
      </entry>
    </enum>
    <enum name="LAV_COUNTER_GROUP">
      <description>What a LAV_COUNTER counts.</description>
      <entry value="0" name="LAV_COUNTER_GROUP_REJECTED">
        <description>Messages ingestion rejected, by reason.</description>
      </entry>
      <entry value="1" name="LAV_COUNTER_GROUP_DROPPED">
        <description>Frames dropped before ingestion (rate limit, spoofed vehicle ids, inbox full), by reason.</description>
      </entry>
      <entry value="2" name="LAV_COUNTER_GROUP_SIGNING">
        <description>Signature checks on one link ("listen good", "listen wrong_key", ...).</description>
      </entry>
    </enum>
    <enum name="LAV_ZONE_ACTION">
      <description>What a LAV_ZONE message does to the bridge's zones.</description>
      <entry value="0" name="LAV_ZONE_ACTION_ADD_PART">
        <description>One part of a zone (up to 16 vertices): the bridge holds the parts of a zone (sender, zone_id) until it has all its vertices, then adds it or replaces the one with that zone_id. Parts may arrive in any order and be sent again.</description>
      </entry>
      <entry value="1" name="LAV_ZONE_ACTION_REMOVE">
        <description>Remove the zone with this zone_id (reported by this sender); the other fields are ignored.</description>
      </entry>
      <entry value="2" name="LAV_ZONE_ACTION_CLEAR_ALL">
        <description>Remove every zone this sender (system id) reported; the other fields are ignored.</description>
      </entry>
    </enum>
    <enum name="LAV_ZONE_KIND">
      <description>The shape of a zone and what it forbids.</description>
      <entry value="0" name="LAV_ZONE_KIND_EXCLUSION_POLYGON">
        <description>A no-fly polygon: the planner keeps every leg planner.margin_m away from it.</description>
      </entry>
      <entry value="1" name="LAV_ZONE_KIND_INCLUSION_POLYGON">
        <description>The operating area: every leg stays inside it, planner.margin_m from its edge (at most one).</description>
      </entry>
      <entry value="2" name="LAV_ZONE_KIND_EXCLUSION_CIRCLE">
        <description>A no-fly circle (one vertex: its centre; radius), planned as a threat circle.</description>
      </entry>
      <entry value="3" name="LAV_ZONE_KIND_INCLUSION_CIRCLE">
        <description>The operating area as a circle (one vertex: its centre; radius).</description>
      </entry>
    </enum>
    <enum name="LAV_ZONE_SOURCE">
      <description>Where a zone of the bridge's picture came from (LAV_ZONE_ITEM.source).</description>
      <entry value="0" name="LAV_ZONE_SOURCE_LAV">
        <description>LAV_ZONE messages from system source_system.</description>
      </entry>
      <entry value="1" name="LAV_ZONE_SOURCE_FENCE">
        <description>The vehicle's geofence (zone_id is the seq of the zone's first fence item).</description>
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
      <extensions/>
      <field type="float" name="ttl" units="s">The threat expires this long after the bridge received it (0: never). A MAVLink 2 extension: senders without it send 0.</field>
    </message>
    <message id="43001" name="LAV_TARGET">
      <description>The target the vehicle must reach and loiter at.</description>
      <field type="int32_t" name="lat" units="degE7">Latitude of the target.</field>
      <field type="int32_t" name="lon" units="degE7">Longitude of the target.</field>
      <field type="float" name="alt" units="m">Altitude above home.</field>
      <field type="float" name="loiter_radius" units="m">Loiter radius at the target.</field>
      <extensions/>
      <field type="uint8_t" name="vehicle">System id of the vehicle this target is for; 0: every vehicle of the bridge (a MAVLink 2 extension: senders without it send 0).</field>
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
      <field type="uint8_t" name="vehicle">System id of the vehicle this cycle planned for (a bridge serves several).</field>
      <field type="float" name="separation" units="m">The separation certificate: the smallest predicted distance between this plan and any other vehicle of the bridge within the horizon (NaN: no other vehicle, or all vertically separated).</field>
      <field type="uint8_t" name="separation_system">System id of the vehicle at that smallest distance (0: none).</field>
      <field type="float" name="separation_time" units="s">When that smallest distance is predicted, seconds after the cycle planned (NaN: none).</field>
      <field type="float" name="separation_required" units="m">The separation required at that moment: fleet.separation_m plus the buffer that grows with look-ahead (NaN: none).</field>
      <field type="uint8_t" name="refused">1 if the vehicle stored this cycle's plan but refuses to fly it (PX4's navigator, after its mission manager ACCEPTED the upload), or the bridge did not upload a plan the vehicle's parameters say it would refuse; the reason is in the cycle's STATUSTEXT. 0 otherwise.</field>
      <field type="float" name="queued_age" units="s">On a PLANNING mark: how long before the mark the bridge queued the job, the moment its plan is made for (a replay plans it at the mark's time less this). NaN otherwise.</field>
    </message>
    <message id="43003" name="LAV_ACK">
      <description>The bridge's immediate answer to a LAV_THREAT or LAV_TARGET that passed its signature check: accepted or rejected (with the reason). An accepted command is followed by one LAV_CYCLE with the same command, seq and threat_id.</description>
      <field type="uint8_t" name="target_system">System id of the command's sender.</field>
      <field type="uint8_t" name="target_component">Component id of the command's sender.</field>
      <field type="uint32_t" name="command">Message id of the answered command (43000 LAV_THREAT, 43001 LAV_TARGET).</field>
      <field type="uint8_t" name="seq">MAVLink sequence number of the answered frame (the sender's correlation).</field>
      <field type="uint32_t" name="threat_id">threat_id of the answered LAV_THREAT (0 for LAV_TARGET).</field>
      <field type="uint8_t" name="action" enum="LAV_THREAT_ACTION">action of the answered LAV_THREAT (0 for LAV_TARGET).</field>
      <field type="uint8_t" name="result" enum="LAV_RESULT">Accepted or rejected.</field>
      <field type="uint8_t" name="reason" enum="LAV_REASON">Why it was rejected (LAV_REASON_NONE if accepted).</field>
      <field type="uint8_t" name="changed">1 if the command changed the bridge's threat picture or target, else 0.</field>
      <field type="char[50]" name="text">What happened, for people: "threat lav:255:7 added", "radius out of range".</field>
      <extensions/>
      <field type="char[100]" name="detail">A rejection in full, for people: what was wrong and what the bridge allows ("812 km from home, beyond limits.area_km = 500 km; latitude and longitude swapped?"). Empty when text says it all, and from senders without this extension.</field>
    </message>
    <message id="43004" name="LAV_CYCLE">
      <description>One planning cycle, or why none followed a command. Sent after an accepted command (command, seq, threat_id as in its LAV_ACK; request_id 0), and after LAV_STATUS for the recent cycles (request_id of the LAV_STATUS_REQUEST; index/count).</description>
      <field type="uint8_t" name="target_system">System id of the requester.</field>
      <field type="uint8_t" name="target_component">Component id of the requester.</field>
      <field type="uint32_t" name="command">Message id of the command this reports on (0 in a status answer).</field>
      <field type="uint8_t" name="seq">Sequence number of the command's frame (0 in a status answer).</field>
      <field type="uint32_t" name="threat_id">threat_id of the command (0 otherwise).</field>
      <field type="uint16_t" name="request_id">request_id of the LAV_STATUS_REQUEST answered (0 after a command).</field>
      <field type="uint8_t" name="index">Position of this cycle in a status answer, oldest first (0 after a command).</field>
      <field type="uint8_t" name="count">Number of cycles in a status answer (1 after a command).</field>
      <field type="uint8_t" name="kind" enum="LAV_CYCLE_KIND">A cycle, or why there was none.</field>
      <field type="uint32_t" name="cycle">Cycle number (as in LAV_PLAN_STATUS.replan_count and the STATUSTEXT "replan N:"); 0 if kind is not CYCLE.</field>
      <field type="uint8_t" name="state" enum="LAV_PLAN_STATE">How the cycle ended.</field>
      <field type="uint8_t" name="upload" enum="MAV_MISSION_RESULT">The vehicle's answer to the upload (255: no upload in this cycle).</field>
      <field type="uint8_t" name="on_vehicle">1 if the vehicle holds this cycle's plan (it ACCEPTED the upload), else 0.</field>
      <field type="uint16_t" name="items">Mission items of this cycle's plan (0 if none).</field>
      <field type="uint16_t" name="threats">Threats in the world this cycle planned for.</field>
      <field type="float" name="cost">Cost of the cycle's plan (NaN if none).</field>
      <field type="float" name="planning_ms" units="ms">Planning time (NaN if it did not plan).</field>
      <field type="float" name="upload_ms" units="ms">Upload time, current item included (NaN if no upload).</field>
      <field type="float" name="age" units="s">How long ago the cycle ended.</field>
      <field type="char[80]" name="text">The cycle's report line for people, with its triggers (as in the bridge's STATUSTEXT, cut to 80 characters).</field>
    </message>
    <message id="43005" name="LAV_THREAT_LIST_REQUEST">
      <description>Ask the bridge for its threat picture; answered with LAV_THREAT_ITEMs.</description>
      <field type="uint8_t" name="target_system">System id of the bridge.</field>
      <field type="uint8_t" name="target_component">Component id of the bridge.</field>
      <field type="uint16_t" name="request_id">Chosen by the requester, echoed in the answer.</field>
    </message>
    <message id="43006" name="LAV_THREAT_ITEM">
      <description>One threat of the bridge's picture, in answer to LAV_THREAT_LIST_REQUEST. An empty picture is one LAV_THREAT_ITEM with count 0 (its other fields mean nothing).</description>
      <field type="uint8_t" name="target_system">System id of the requester.</field>
      <field type="uint8_t" name="target_component">Component id of the requester.</field>
      <field type="uint16_t" name="request_id">request_id of the request answered.</field>
      <field type="uint16_t" name="index">Position in the picture (0 .. count-1, ordered by source and id).</field>
      <field type="uint16_t" name="count">Number of threats in the picture.</field>
      <field type="uint32_t" name="threat_id">The sender's threat_id (LAV), ICAO address (ADSB) or fence item seq (FENCE).</field>
      <field type="uint8_t" name="source" enum="LAV_THREAT_SOURCE">Where the threat came from.</field>
      <field type="uint8_t" name="source_system">System id of the LAV_THREAT's sender, or of the vehicle whose geofence holds the circle (FENCE); 0 for ADSB.</field>
      <field type="int32_t" name="lat" units="degE7">Latitude of the centre when last observed.</field>
      <field type="int32_t" name="lon" units="degE7">Longitude of the centre when last observed.</field>
      <field type="float" name="radius" units="m">Radius.</field>
      <field type="float" name="degree">Threat degree.</field>
      <field type="float" name="vel_north" units="m/s">Velocity north.</field>
      <field type="float" name="vel_east" units="m/s">Velocity east.</field>
      <field type="float" name="age" units="s">Time since the last observation (NaN: a fence circle, which has none).</field>
      <field type="float" name="expires_in" units="s">Time until the threat expires (NaN: never; ADS-B tracks expire adsb.stale_s after their last report).</field>
    </message>
    <message id="43007" name="LAV_STATUS_REQUEST">
      <description>Ask the bridge for its status; answered with LAV_STATUS, LAV_CYCLEs and LAV_COUNTERs.</description>
      <field type="uint8_t" name="target_system">System id of the bridge.</field>
      <field type="uint8_t" name="target_component">Component id of the bridge.</field>
      <field type="uint16_t" name="request_id">Chosen by the requester, echoed in the answer.</field>
    </message>
    <message id="43008" name="LAV_STATUS">
      <description>The bridge at a glance, in answer to LAV_STATUS_REQUEST (what `lavlink status` shows).</description>
      <field type="uint8_t" name="target_system">System id of the requester.</field>
      <field type="uint8_t" name="target_component">Component id of the requester.</field>
      <field type="uint16_t" name="request_id">request_id of the request answered.</field>
      <field type="float" name="uptime" units="s">Time since the bridge started.</field>
      <field type="uint8_t" name="state" enum="LAV_PLAN_STATE">Planner state now.</field>
      <field type="uint32_t" name="cycles">Planning cycles since start.</field>
      <field type="uint32_t" name="uploads_accepted">Uploads the vehicle ACCEPTED.</field>
      <field type="uint32_t" name="uploads_failed">Uploads that failed.</field>
      <field type="uint32_t" name="infeasible">Cycles that found no feasible path.</field>
      <field type="uint32_t" name="errors">Cycles that ended in ERROR.</field>
      <field type="uint32_t" name="holds">Cycles that left the vehicle in its hold mode.</field>
      <field type="uint32_t" name="mission_restores">Times the bridge restored its plan on the vehicle.</field>
      <field type="uint16_t" name="threats">Threats in force.</field>
      <field type="uint8_t" name="vehicle_lost">1 if no vehicle heartbeat for 5 s.</field>
      <field type="float" name="heartbeat_age" units="s">Time since the last vehicle heartbeat (NaN: none yet).</field>
      <field type="uint8_t" name="autopilot" enum="MAV_AUTOPILOT">The vehicle's autopilot (HEARTBEAT.autopilot; 255 unknown).</field>
      <field type="uint32_t" name="custom_mode">The vehicle's HEARTBEAT.custom_mode.</field>
      <field type="int32_t" name="lat" units="degE7">Vehicle latitude (0 with position_valid 0).</field>
      <field type="int32_t" name="lon" units="degE7">Vehicle longitude.</field>
      <field type="float" name="rel_alt" units="m">Vehicle altitude above home.</field>
      <field type="uint8_t" name="position_valid">1 if the bridge has a vehicle position.</field>
      <field type="float" name="position_age" units="s">Time since that position.</field>
      <field type="int16_t" name="mission_current">The item the vehicle flies (MISSION_CURRENT.seq; -1 unknown).</field>
      <field type="int32_t" name="target_lat" units="degE7">Target latitude.</field>
      <field type="int32_t" name="target_lon" units="degE7">Target longitude.</field>
      <field type="uint8_t" name="target_valid">1 if the bridge has a target.</field>
      <field type="uint32_t" name="plan_cycle">Cycle of the plan in force (0: none).</field>
      <field type="uint16_t" name="plan_items">Mission items of the plan in force.</field>
      <field type="float" name="plan_cost">Cost of the plan in force (NaN: none).</field>
      <field type="uint32_t" name="rejected">Messages ingestion rejected (total; LAV_COUNTERs by reason).</field>
      <field type="uint32_t" name="dropped">Frames dropped before ingestion (total).</field>
      <field type="uint32_t" name="signing_rejected">Frames the signature checks rejected (all links).</field>
      <field type="uint8_t" name="listen_signed">1 if the listen link requires signatures.</field>
      <field type="uint8_t" name="vehicle_signed">1 if the vehicle link requires signatures.</field>
      <field type="uint8_t" name="fence_mirror">1 if the bridge mirrors its threat picture into the vehicle's geofence.</field>
      <field type="uint8_t" name="cycles_sent">Number of LAV_CYCLEs that follow (the recent cycles).</field>
      <field type="uint8_t" name="counters_sent">Number of LAV_COUNTERs that follow.</field>
      <extensions/>
      <field type="uint8_t" name="vehicles_sent">Number of LAV_VEHICLE_STATUSes that follow, one per vehicle of the bridge (the vehicle fields above describe the first).</field>
      <field type="uint8_t" name="target_origin" enum="LAV_TARGET_ORIGIN">Where the target came from (0 from senders without this extension).</field>
      <field type="int32_t" name="saved_target_lat" units="degE7">Latitude of the target the last run saved, when the bridge did not take it (saved_target_unused = 1).</field>
      <field type="int32_t" name="saved_target_lon" units="degE7">Longitude of that saved target.</field>
      <field type="uint8_t" name="saved_target_unused">1 if the last run saved another target than the one in use (--target won), else 0.</field>
    </message>
    <message id="43009" name="LAV_COUNTER">
      <description>One counter of the bridge's, in a status answer.</description>
      <field type="uint8_t" name="target_system">System id of the requester.</field>
      <field type="uint8_t" name="target_component">Component id of the requester.</field>
      <field type="uint16_t" name="request_id">request_id of the LAV_STATUS_REQUEST answered.</field>
      <field type="uint8_t" name="index">Position in the answer (0 .. count-1).</field>
      <field type="uint8_t" name="count">Number of counters in the answer.</field>
      <field type="uint8_t" name="group" enum="LAV_COUNTER_GROUP">What it counts.</field>
      <field type="uint32_t" name="value">The count.</field>
      <field type="char[48]" name="name">The reason or counter name ("radius out of range", "listen wrong_key").</field>
    </message>
    <message id="43010" name="LAV_VEHICLE_STATUS">
      <description>One vehicle of the bridge, in a status answer (after LAV_STATUS, before the LAV_CYCLEs).</description>
      <field type="uint8_t" name="target_system">System id of the requester.</field>
      <field type="uint8_t" name="target_component">Component id of the requester.</field>
      <field type="uint16_t" name="request_id">request_id of the LAV_STATUS_REQUEST answered.</field>
      <field type="uint8_t" name="index">Position in the answer (0 .. count-1, by system id).</field>
      <field type="uint8_t" name="count">Number of vehicles in the answer.</field>
      <field type="uint8_t" name="system">The vehicle's system id.</field>
      <field type="uint8_t" name="link">The bridge's vehicle link it is on (1: the first --vehicle; 0: not heard yet).</field>
      <field type="uint8_t" name="autopilot" enum="MAV_AUTOPILOT">Its autopilot (HEARTBEAT.autopilot; 255 unknown).</field>
      <field type="uint32_t" name="custom_mode">Its HEARTBEAT.custom_mode.</field>
      <field type="uint8_t" name="lost">1 if no heartbeat for 5 s.</field>
      <field type="float" name="heartbeat_age" units="s">Time since its last heartbeat (NaN: none yet).</field>
      <field type="uint8_t" name="position_valid">1 if the bridge has its position.</field>
      <field type="float" name="position_age" units="s">Time since that position (NaN: none).</field>
      <field type="int32_t" name="lat" units="degE7">Latitude (0 with position_valid 0).</field>
      <field type="int32_t" name="lon" units="degE7">Longitude.</field>
      <field type="float" name="rel_alt" units="m">Altitude above home.</field>
      <field type="float" name="ground_speed" units="m/s">Ground speed.</field>
      <field type="int16_t" name="mission_current">The item it flies (-1 unknown).</field>
      <field type="uint8_t" name="state" enum="LAV_PLAN_STATE">How its last cycle ended.</field>
      <field type="uint32_t" name="plan_cycle">Cycle of its plan in force (0: none).</field>
      <field type="uint16_t" name="plan_items">Mission items of its plan in force.</field>
      <field type="float" name="plan_cost">Cost of its plan in force (NaN: none).</field>
      <field type="uint32_t" name="last_cycle">Its last cycle (0: none).</field>
      <field type="float" name="last_cycle_age" units="s">How long ago its last cycle ended (NaN: none).</field>
      <field type="float" name="separation" units="m">Smallest predicted distance to another vehicle: the bridge's latest re-prediction from the vehicles' fixes (every second), or its plan in force's certificate before the first (NaN: none, or no other vehicle within reach).</field>
      <field type="uint8_t" name="separation_system">The vehicle at that distance (0: none).</field>
      <field type="float" name="separation_time" units="s">When, seconds from now (NaN: none).</field>
      <field type="float" name="separation_required" units="m">The separation required then (NaN: none).</field>
      <field type="int16_t" name="priority">Its priority ([[vehicle]] priority: higher plans first, the others give way).</field>
      <field type="float" name="altitude" units="m">Its cruise altitude above home.</field>
      <field type="uint8_t" name="target_valid">1 if it has a target.</field>
      <field type="int32_t" name="target_lat" units="degE7">Its target's latitude.</field>
      <field type="int32_t" name="target_lon" units="degE7">Its target's longitude.</field>
      <field type="uint32_t" name="cycles">Its planning cycles.</field>
      <field type="uint32_t" name="uploads_accepted">Its uploads ACCEPTED.</field>
      <field type="uint32_t" name="uploads_failed">Its uploads that failed.</field>
      <field type="uint32_t" name="mission_restores">Times the bridge restored its plan on it.</field>
    </message>
    <message id="43011" name="LAV_PLAN_REQUEST">
      <description>Ask the bridge for the route of each vehicle's plan in force (what a map draws); answered with LAV_PLAN_POINTs.</description>
      <field type="uint8_t" name="target_system">System id of the bridge.</field>
      <field type="uint8_t" name="target_component">Component id of the bridge.</field>
      <field type="uint16_t" name="request_id">Chosen by the requester, echoed in the answer.</field>
      <field type="uint8_t" name="vehicle">System id of the one vehicle asked for (0: every vehicle).</field>
    </message>
    <message id="43012" name="LAV_PLAN_POINT">
      <description>One point of one vehicle's route (its plan in force, from the vehicle's position when planned to the target), in answer to LAV_PLAN_REQUEST. No plan: one LAV_PLAN_POINT with count 0 (its other fields mean nothing).</description>
      <field type="uint8_t" name="target_system">System id of the requester.</field>
      <field type="uint8_t" name="target_component">Component id of the requester.</field>
      <field type="uint16_t" name="request_id">request_id of the request answered.</field>
      <field type="uint16_t" name="index">Position in the answer (0 .. count-1: vehicles by system id, each route in order).</field>
      <field type="uint16_t" name="count">Points in the answer.</field>
      <field type="uint8_t" name="vehicle">System id of the vehicle whose route this point is on.</field>
      <field type="uint32_t" name="cycle">The cycle of that vehicle's plan in force.</field>
      <field type="uint16_t" name="seq">The point's place on the vehicle's route (0 .. points-1).</field>
      <field type="uint16_t" name="points">Points of the vehicle's route.</field>
      <field type="int32_t" name="lat" units="degE7">Latitude.</field>
      <field type="int32_t" name="lon" units="degE7">Longitude.</field>
    </message>
    <message id="43020" name="LAV_ZONE">
      <description>A zone for the planner (a no-fly polygon or circle, or the operating area), sent by a ground station in parts of up to 16 vertices. The bridge answers every part with LAV_ACK (command 43020, threat_id = zone_id, action): accepted ("part held", or the zone added once its last vertex arrived) or rejected with the reason (a self-intersecting polygon, fewer than 3 vertices, too many, a non-finite or out-of-range coordinate, beyond the planning area). The part that completes a zone, and REMOVE and CLEAR_ALL, are then followed by one LAV_CYCLE, as for LAV_THREAT.</description>
      <field type="uint32_t" name="zone_id">Zone identifier, unique per sender.</field>
      <field type="uint8_t" name="action" enum="LAV_ZONE_ACTION">What to do.</field>
      <field type="uint8_t" name="kind" enum="LAV_ZONE_KIND">The zone's shape and what it forbids.</field>
      <field type="uint16_t" name="count">Vertices of the whole zone (1 for a circle).</field>
      <field type="uint16_t" name="first">Index of this part's first vertex in the zone (0 .. count-1).</field>
      <field type="uint8_t" name="points">Vertices in this part (1 .. 16).</field>
      <field type="int32_t[16]" name="lat" units="degE7">Latitudes of this part's vertices (a circle: its centre).</field>
      <field type="int32_t[16]" name="lon" units="degE7">Longitudes of this part's vertices.</field>
      <field type="float" name="radius" units="m">Radius of a circle (0 for a polygon).</field>
    </message>
    <message id="43021" name="LAV_ZONE_LIST_REQUEST">
      <description>Ask the bridge for its zones; answered with LAV_ZONE_ITEMs.</description>
      <field type="uint8_t" name="target_system">System id of the bridge.</field>
      <field type="uint8_t" name="target_component">Component id of the bridge.</field>
      <field type="uint16_t" name="request_id">Chosen by the requester, echoed in the answer.</field>
    </message>
    <message id="43022" name="LAV_ZONE_ITEM">
      <description>One part (up to 16 vertices) of one zone of the bridge's picture, in answer to LAV_ZONE_LIST_REQUEST. No zones: one LAV_ZONE_ITEM with count 0 (its other fields mean nothing).</description>
      <field type="uint8_t" name="target_system">System id of the requester.</field>
      <field type="uint8_t" name="target_component">Component id of the requester.</field>
      <field type="uint16_t" name="request_id">request_id of the request answered.</field>
      <field type="uint16_t" name="index">Position of this part in the answer (0 .. count-1, zones ordered by source and id).</field>
      <field type="uint16_t" name="count">Parts in the answer.</field>
      <field type="uint32_t" name="zone_id">The sender's zone_id (LAV) or the seq of the zone's first fence item (FENCE).</field>
      <field type="uint8_t" name="source" enum="LAV_ZONE_SOURCE">Where the zone came from.</field>
      <field type="uint8_t" name="source_system">System id of the LAV_ZONE's sender, or of the vehicle whose geofence holds the zone (FENCE).</field>
      <field type="uint8_t" name="kind" enum="LAV_ZONE_KIND">The zone's shape and what it forbids.</field>
      <field type="uint16_t" name="vertices">Vertices of the whole zone (1 for a circle).</field>
      <field type="uint16_t" name="first">Index of this part's first vertex in the zone.</field>
      <field type="uint8_t" name="points">Vertices in this part.</field>
      <field type="int32_t[16]" name="lat" units="degE7">Latitudes of this part's vertices.</field>
      <field type="int32_t[16]" name="lon" units="degE7">Longitudes of this part's vertices.</field>
      <field type="float" name="radius" units="m">Radius of a circle (0 for a polygon).</field>
    </message>
  </messages>
</mavlink>
