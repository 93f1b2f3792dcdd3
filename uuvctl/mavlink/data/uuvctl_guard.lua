-- uuvctl guard: the thrusters follow one uuvctl bridge, only within an
-- arming that bridge commanded, and only in the mode it asked for. Runs on
-- the autopilot (ArduPilot Lua scripting), so it keeps its promises when
-- the bridge, the link or the companion computer dies.
--
-- Promises:
--  * Each thruster PWM is written with a timeout that ends HOLD_MS after
--    the command arrived: a silent bridge gives the outputs back to
--    ArduSub's own mixer by itself.
--  * Nothing is written while ArduSub is disarmed; a disarm from anyone
--    hands the outputs back at once (a write with timeout 0).
--  * ArduSub's mode wins: the outputs are driven only in the mode the
--    owner's arm command named and ArduSub confirmed. Any other mode (a
--    station, an RC switch, a failsafe: SURFACE on a leak or a low
--    battery, ALT_HOLD on a lost GCS) hands them back at once, and nothing
--    is driven again until a new arm command of the owner.
--  * An arming is driven only if the owner itself commanded it
--    (COMMAND_LONG or COMMAND_INT 400 from the owner's system and
--    component, naming its session). A pilot who arms from a ground
--    station flies ArduSub's own mix.
--  * One bridge at a time, known by its MAVLink system and component. A new
--    owner is followed only while ArduSub is disarmed; an owner silent for
--    OWNER_MS is released, and if that happens while armed nobody drives
--    until a disarm and a new arm.
--  * Freshness: within a session the sequence must increase, so a
--    recorded packet is refused; a session once left is never taken again.
--  * SERVOn_FUNCTION and RC_OVERRIDE_TIME are never changed.
--
-- Protocol (uuvctl.mavlink.guard is the other end). The bridge sends
-- ACTUATOR_CONTROL_TARGET (id 140), which ArduSub itself ignores:
--   time_usec bytes 0-1: the bridge's session (1..65535), renewed at each
--             arm request; bytes 2-3: MAGIC; bytes 4-7: the sequence;
--   controls[i]: PWM [us] for servo output i + 1, 0 = leave it to ArduSub;
--   group_mlx: 1 = drive these outputs, 0 = hold the session, drive nothing.
-- The arm command (400, param1 = 1) carries the session in param3 and the
-- ArduSub mode number it will drive in in param4.
-- The guard reports every REPORT_MS as NAMED_VALUE_FLOAT, in this order:
-- UVG_VER (VERSION), UVG_RUN (this run of the script, from its start
-- time), UVG_OWN (owner system * 256 + component, 0 = none), UVG_SEQ (the
-- owner's last accepted sequence, mod 2^24), UVG_LIC (1 while this arming
-- is the owner's), UVG_DSQ (disarms seen), UVG_DIS (who sent the last
-- disarm command, system * 256 + component; 0 = no command: a failsafe, an
-- RC switch or a button), UVG_MSQ (times it handed back for a mode),
-- UVG_MTO (the mode of the last of them), UVG_MRS (ArduSub's reason for
-- it, ModeReason), UVG_MBY (who sent
-- the last DO_SET_MODE command before it, 0 = none). Events go out as STATUSTEXT.

local VERSION = 2
local MSG_ACTUATOR = 140
local MSG_COMMAND_LONG = 76
local MSG_COMMAND_INT = 75
local CMD_DO_SET_MODE = 176
local CMD_ARM_DISARM = 400
local MAGIC = 0x5547
local PERIOD_MS = 10
local HOLD_MS = 250      -- <= 0.3 s: a dead bridge hands back within this (+ one loop)
local OWNER_MS = 1000    -- an owner silent this long is released
local REPORT_MS = 250
local CMD_MS = 2000      -- a command this recent explains a disarm, an arming or a mode
local PWM_MIN, PWM_MAX = 1100, 1900
local NEUTRAL = 1500
local N_OUT = 8
local TEXT_GAP_MS = 5000

local owner_sys, owner_comp = 0, 0  -- 0, 0: nobody
local session, seq = 0, -1
local used = {}           -- sessions left or released: never taken again
local cmd_ms = -1000000   -- arrival of the owner's last command
local drive = false
local pwm = {}
local writing = false     -- outputs written and not yet handed back
local licensed = false    -- this arming is the owner's
local lic_mode = -1       -- the mode it was licensed in
local arm_req = nil       -- the owner's last arm command: {session, mode, ms}
local run = millis():toint() % 16777215 + 1
local last_report = -1000000
local quiet = {}          -- last time of each rate-limited text
local was_armed = arming:is_armed()
local disarms, disarm_by = 0, 0
local disarm_cmd_id, disarm_cmd_ms = 0, -1000000
local mode_cmd_id, mode_cmd_ms = 0, -1000000
local yields, yield_mode, yield_reason, yield_by = 0, 0, 0, 0

local function text(severity, s)
  gcs:send_text(severity, "uuvctl guard: " .. s)  -- STATUSTEXT holds 50 characters
end

local function rare_text(key, t, severity, s)
  if t - (quiet[key] or -TEXT_GAP_MS - 1) > TEXT_GAP_MS then
    quiet[key] = t
    text(severity, s)
  end
end

local function who(sys, comp)
  return string.format("%d/%d", sys, comp)
end

local function hand_back()
  -- timeout 0: ArduSub's own output from its next loop
  for i = 0, N_OUT - 1 do
    if pwm[i + 1] ~= nil and pwm[i + 1] ~= 0 then
      SRV_Channels:set_output_pwm_chan_timeout(i, NEUTRAL, 0)
    end
  end
  writing = false
end

local function unlicense()
  licensed, lic_mode = false, -1
  if writing then
    hand_back()
  end
end

local function report(now)
  gcs:send_named_float("UVG_VER", VERSION)
  gcs:send_named_float("UVG_RUN", run)
  gcs:send_named_float("UVG_OWN", owner_sys * 256 + owner_comp)
  gcs:send_named_float("UVG_SEQ", seq >= 0 and seq % 16777216 or 0)
  gcs:send_named_float("UVG_LIC", licensed and 1 or 0)
  gcs:send_named_float("UVG_DSQ", disarms)
  gcs:send_named_float("UVG_DIS", disarm_by)
  gcs:send_named_float("UVG_MSQ", yields)
  gcs:send_named_float("UVG_MTO", yield_mode)
  gcs:send_named_float("UVG_MRS", yield_reason)
  gcs:send_named_float("UVG_MBY", yield_by)
  last_report = now
end

local function release(now, why)
  text(5, string.format("released %s: %s", who(owner_sys, owner_comp), why))
  used[session] = true
  owner_sys, owner_comp, session, seq = 0, 0, 0, -1
  drive = false
  unlicense()
  report(now)  -- at once: the bridge learns it lost the guard
end

local function arm_request_for(sess, t)
  return arm_req ~= nil and arm_req.session == sess and t - arm_req.ms <= CMD_MS
end

local function on_actuator(msg, t, armed)
  local sys, comp = string.unpack("<BB", msg, 8)
  local sess, magic, n = string.unpack("<I2I2I4", msg, 13)
  if magic ~= MAGIC or sess == 0 then
    return
  end
  local values = { string.unpack("<ffffffff", msg, 21) }
  local mode = string.unpack("<B", msg, 53)
  for i = 1, N_OUT do
    local v = values[i]
    if v ~= 0 and not (v >= PWM_MIN and v <= PWM_MAX) then  -- NaN fails both
      rare_text("bad", t, 4, "refused bad PWM from " .. who(sys, comp))
      return
    end
  end
  if owner_sys == 0 then
    if armed then
      rare_text("armed", t, 4, "ignoring " .. who(sys, comp) .. ": armed, no owner")
      return
    end
    if used[sess] then
      rare_text("stale", t, 4, "refused an old session from " .. who(sys, comp))
      return
    end
    owner_sys, owner_comp, session, seq = sys, comp, sess, -1
    text(6, "following " .. who(sys, comp))
  elseif sys ~= owner_sys or comp ~= owner_comp then
    rare_text("other", t, 4, string.format("ignoring %s: follows %s", who(sys, comp), who(owner_sys, owner_comp)))
    return
  elseif sess ~= session then
    -- a new session: only while disarmed or for the owner's arm command
    if used[sess] or (armed and not arm_request_for(sess, t)) then
      rare_text("stale", t, 4, "refused a session from " .. who(sys, comp))
      return
    end
    used[session] = true
    session, seq = sess, -1
    unlicense()
  end
  if n <= seq then
    rare_text("replay", t, 4, "refused a replayed command from " .. who(sys, comp))
    return
  end
  seq = n
  cmd_ms = t
  drive = mode == 1
  for i = 1, N_OUT do
    pwm[i] = math.floor(values[i] + 0.5)
  end
end

local function on_command(msg, t)
  local sys, comp = string.unpack("<BB", msg, 8)
  -- COMMAND_LONG and COMMAND_INT alike: param1..param4 floats first, the command at payload byte 28
  local p1, _, p3, p4 = string.unpack("<ffff", msg, 13)
  local command = string.unpack("<I2", msg, 41)
  if command == CMD_ARM_DISARM and p1 == 0 then
    disarm_cmd_id, disarm_cmd_ms = sys * 256 + comp, t
  elseif command == CMD_ARM_DISARM and p1 == 1 and sys == owner_sys and comp == owner_comp then
    arm_req = { session = math.floor(p3), mode = math.floor(p4), ms = t }
  elseif command == CMD_DO_SET_MODE then
    mode_cmd_id, mode_cmd_ms = sys * 256 + comp, t
  end
end

function update()
  local armed = arming:is_armed()
  for _ = 1, 16 do
    local msg, _, t = mavlink:receive_chan()
    if not msg then
      break
    end
    local id = string.unpack("<I3", msg, 10)
    if id == MSG_ACTUATOR then
      on_actuator(msg, t:toint(), armed)
    elseif id == MSG_COMMAND_LONG or id == MSG_COMMAND_INT then
      on_command(msg, t:toint())
    end
  end
  local now = millis():toint()
  local mode = vehicle:get_mode()
  if was_armed and not armed then
    disarms = disarms + 1
    disarm_by = (now - disarm_cmd_ms <= CMD_MS) and disarm_cmd_id or 0
    if disarm_by ~= 0 then
      text(5, "disarmed by " .. who(disarm_by // 256, disarm_by % 256))
    else
      text(5, "disarmed, not by a command")
    end
    unlicense()
    arm_req = nil
    report(now)
  end
  was_armed = armed
  if owner_sys ~= 0 and now - cmd_ms > OWNER_MS then
    release(now, armed and "silent; nobody drives until a disarm" or "silent")
  end
  if licensed and mode ~= lic_mode then
    -- ArduSub's mode wins: hand back now, and stay out until the owner arms again
    yields, yield_mode = yields + 1, mode
    yield_reason = vehicle:get_control_mode_reason()
    yield_by = (now - mode_cmd_ms <= CMD_MS) and mode_cmd_id or 0
    unlicense()
    arm_req = nil
    text(4, string.format("mode %d (reason %d): handed back", mode, yield_reason))
    report(now)
  end
  if armed and not licensed and owner_sys ~= 0 and arm_request_for(session, now) and mode == arm_req.mode then
    licensed, lic_mode = true, mode
    arm_req = nil
    text(6, string.format("armed by %s: drives in mode %d", who(owner_sys, owner_comp), mode))
    report(now)
  end
  local left = HOLD_MS - (now - cmd_ms)
  if armed and licensed and drive and owner_sys ~= 0 and left > 0 then
    for i = 0, N_OUT - 1 do
      local v = pwm[i + 1]
      if v ~= nil and v ~= 0 then
        SRV_Channels:set_output_pwm_chan_timeout(i, v, left)
      end
    end
    writing = true
  elseif writing then
    hand_back()
  end
  if now - last_report >= REPORT_MS then
    report(now)
  end
  return update, PERIOD_MS
end

-- (queue length, message ids): ArduPilot keeps both from the first script
-- of a boot, so a newer guard installed without a reboot must not ask for more ids
mavlink:init(16, 3)
mavlink:register_rx_msgid(MSG_ACTUATOR)
mavlink:register_rx_msgid(MSG_COMMAND_LONG)
mavlink:register_rx_msgid(MSG_COMMAND_INT)
text(6, string.format("version %d running", VERSION))
return update, PERIOD_MS
