-- uuvctl guard: the thrusters follow one uuvctl bridge, and only while ArduSub
-- is armed. Runs on the autopilot (ArduPilot Lua scripting), so it keeps
-- its promises when the bridge, the link or the companion computer dies.
--
-- Promises:
--  * Each thruster PWM is written with a timeout that ends HOLD_MS after
--    the command arrived: a silent bridge gives the outputs back to
--    ArduSub's own mixer by itself.
--  * Nothing is written while ArduSub is disarmed; a disarm from anyone
--    hands the outputs back at once (a write with timeout 0).
--  * SERVOn_FUNCTION and RC_OVERRIDE_TIME are never changed.
--  * One bridge at a time, known by its MAVLink system, component and
--    session token. Others are ignored until the owner has been silent
--    for OWNER_MS.
--
-- Protocol (uuvctl.mavlink.guard is the other end). The bridge sends
-- ACTUATOR_CONTROL_TARGET (id 140), which ArduSub itself ignores:
--   time_usec bytes 0-1: the bridge's session token (1..65535),
--             bytes 2-3: MAGIC;
--   controls[i]: PWM [us] for servo output i + 1, 0 = leave it to ArduSub;
--   group_mlx: 1 = drive these outputs, 0 = hold the session, drive nothing.
-- The guard reports every REPORT_MS as NAMED_VALUE_FLOAT: UVG_VER (VERSION),
-- UVG_OWN (owner system * 256 + component, 0 = none), UVG_TOK (owner
-- token), UVG_DSQ (disarms seen since the script started), UVG_DIS (who
-- sent the last disarm command, system * 256 + component; 0 = no command:
-- a failsafe, an RC switch or a joystick button). Events go out as STATUSTEXT.

local VERSION = 1
local MSG_ACTUATOR = 140
local MSG_COMMAND_LONG = 76
local MSG_COMMAND_INT = 75
local CMD_ARM_DISARM = 400
local MAGIC = 0x5547
local PERIOD_MS = 10
local HOLD_MS = 250      -- <= 0.3 s: a dead bridge hands back within this (+ one loop)
local OWNER_MS = 1000    -- an owner silent this long is released
local REPORT_MS = 500
local DISARM_CMD_MS = 2000  -- a disarm command this recent explains a disarm
local PWM_MIN, PWM_MAX = 1100, 1900
local NEUTRAL = 1500
local N_OUT = 8

local owner_sys, owner_comp, owner_tok = 0, 0, 0
local cmd_ms = -1000000   -- arrival of the owner's last command
local drive = false
local pwm = {}
local writing = false     -- outputs written and not yet handed back
local last_report = -1000000
local last_ignored_text = -1000000
local last_bad_text = -1000000
local was_armed = arming:is_armed()
local disarms, disarm_by = 0, 0
local disarm_cmd_id, disarm_cmd_ms = 0, -1000000

local function text(severity, s)
  gcs:send_text(severity, "uuvctl guard: " .. s)  -- STATUSTEXT holds 50 characters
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

local function on_actuator(msg, t)
  local sys, comp = string.unpack("<BB", msg, 8)
  local tok, magic = string.unpack("<I2I2", msg, 13)
  if magic ~= MAGIC or tok == 0 then
    return
  end
  local values = { string.unpack("<ffffffff", msg, 21) }
  local mode = string.unpack("<B", msg, 53)
  for i = 1, N_OUT do
    local v = values[i]
    if v ~= 0 and not (v >= PWM_MIN and v <= PWM_MAX) then  -- NaN fails both
      if t - last_bad_text > 5000 then
        last_bad_text = t
        text(4, "refused bad PWM from " .. who(sys, comp))
      end
      return
    end
  end
  local free = owner_tok == 0 or t - cmd_ms > OWNER_MS
  if free and not (sys == owner_sys and comp == owner_comp and tok == owner_tok) then
    owner_sys, owner_comp, owner_tok = sys, comp, tok
    text(6, string.format("following %s (session %d)", who(sys, comp), tok))
  elseif sys ~= owner_sys or comp ~= owner_comp or tok ~= owner_tok then
    if t - last_ignored_text > 5000 then
      last_ignored_text = t
      text(4, string.format("ignoring %s: follows %s", who(sys, comp), who(owner_sys, owner_comp)))
    end
    return
  end
  cmd_ms = t
  drive = mode == 1
  for i = 1, N_OUT do
    pwm[i] = math.floor(values[i] + 0.5)
  end
end

local function on_command(msg, t)
  local sys, comp = string.unpack("<BB", msg, 8)
  local p1 = string.unpack("<f", msg, 13)
  local command = string.unpack("<I2", msg, 41)  -- COMMAND_LONG and COMMAND_INT alike
  if command == CMD_ARM_DISARM and p1 == 0 then
    disarm_cmd_id, disarm_cmd_ms = sys * 256 + comp, t
  end
end

local function report(now)
  gcs:send_named_float("UVG_VER", VERSION)
  gcs:send_named_float("UVG_OWN", owner_tok ~= 0 and owner_sys * 256 + owner_comp or 0)
  gcs:send_named_float("UVG_TOK", owner_tok)
  gcs:send_named_float("UVG_DSQ", disarms)
  gcs:send_named_float("UVG_DIS", disarm_by)
  last_report = now
end

function update()
  for _ = 1, 16 do
    local msg, _, t = mavlink:receive_chan()
    if not msg then
      break
    end
    local id = string.unpack("<I3", msg, 10)
    if id == MSG_ACTUATOR then
      on_actuator(msg, t:toint())
    elseif id == MSG_COMMAND_LONG or id == MSG_COMMAND_INT then
      on_command(msg, t:toint())
    end
  end
  local now = millis():toint()
  local armed = arming:is_armed()
  if was_armed and not armed then
    disarms = disarms + 1
    disarm_by = (now - disarm_cmd_ms <= DISARM_CMD_MS) and disarm_cmd_id or 0
    if disarm_by ~= 0 then
      text(5, "disarmed by " .. who(disarm_by // 256, disarm_by % 256))
    else
      text(5, "disarmed, not by a command")
    end
    report(now)
  end
  was_armed = armed
  if owner_tok ~= 0 and now - cmd_ms > OWNER_MS then
    text(5, string.format("released %s (session %d)", who(owner_sys, owner_comp), owner_tok))
    owner_sys, owner_comp, owner_tok = 0, 0, 0
  end
  local left = HOLD_MS - (now - cmd_ms)
  if armed and drive and owner_tok ~= 0 and left > 0 then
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

mavlink:init(16, 3)
mavlink:register_rx_msgid(MSG_ACTUATOR)
mavlink:register_rx_msgid(MSG_COMMAND_LONG)
mavlink:register_rx_msgid(MSG_COMMAND_INT)
text(6, string.format("version %d running", VERSION))
return update, PERIOD_MS
