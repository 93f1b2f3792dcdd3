# Surviving mutants of ./run mutate that are equivalent: no input the function
# is meant for tells them from the original. tools/mutate.py matches each entry
# by file, function and the changed lines (from -> to, stripped), and reports
# the mutant as equivalent with this reason. See docs/mutation.md.
#
# Reasons used more than once:
#   cast: np.asarray(v, dtype=float) -> np.asarray(v) (or dtype=None). The
#     inputs are numbers; the values are then combined with float arrays or
#     Python floats, so integer inputs give the same floats either way.
#   unit divisor: x * s -> x / s with s = +-1 is the same IEEE result.

- file: uuvctl/core/frames.py
  function: _world
  from: ["p = np.asarray(p, dtype=float)"]
  to: ["p = np.asarray(p, dtype=None)"]
  reason: "cast: p is then indexed and multiplied by a float array"
- file: uuvctl/core/frames.py
  function: _world
  from: ["p = np.asarray(p, dtype=float)"]
  to: ["p = np.asarray(p, )"]
  reason: "cast: p is then indexed and multiplied by a float array"
- file: uuvctl/core/frames.py
  function: _world
  from: ["return p[..., [1, 0, 2]] * np.array([1.0, 1.0, -1.0])"]
  to: ["return p[..., [1, 0, 2]] / np.array([1.0, 1.0, -1.0])"]
  reason: "unit divisor: dividing by +-1 is multiplying by +-1"
- file: uuvctl/core/frames.py
  function: _body
  from: ["return np.asarray(v, dtype=float) * np.array([1.0, -1.0, -1.0])"]
  to: ["return np.asarray(v, dtype=float) / np.array([1.0, -1.0, -1.0])"]
  reason: "unit divisor: dividing by +-1 is multiplying by +-1"
- file: uuvctl/core/frames.py
  function: _body
  from: ["return np.asarray(v, dtype=float) * np.array([1.0, -1.0, -1.0])"]
  to: ["return np.asarray(v, dtype=None) * np.array([1.0, -1.0, -1.0])"]
  reason: "cast: v is multiplied by a float array"
- file: uuvctl/core/frames.py
  function: _body
  from: ["return np.asarray(v, dtype=float) * np.array([1.0, -1.0, -1.0])"]
  to: ["return np.asarray(v, ) * np.array([1.0, -1.0, -1.0])"]
  reason: "cast: v is multiplied by a float array"
- file: uuvctl/core/frames.py
  function: twist_frd_to_flu
  from: ["nu = np.asarray(nu, dtype=float)"]
  to: ["nu = np.asarray(nu, dtype=None)"]
  reason: "cast: each half goes through _body, which casts"
- file: uuvctl/core/frames.py
  function: twist_frd_to_flu
  from: ["nu = np.asarray(nu, dtype=float)"]
  to: ["nu = np.asarray(nu, )"]
  reason: "cast: each half goes through _body, which casts"

- file: uuvctl/core/control.py
  function: pd_law
  from: ["x, x_d = C(np.asarray(x, dtype=float)), C(np.asarray(x_d, dtype=float))"]
  to: ["x, x_d = C(np.asarray(x, dtype=None)), C(np.asarray(x_d, dtype=float))"]
  reason: "cast: the components are multiplied by the float mask m"
- file: uuvctl/core/control.py
  function: pd_law
  from: ["x, x_d = C(np.asarray(x, dtype=float)), C(np.asarray(x_d, dtype=float))"]
  to: ["x, x_d = C(np.asarray(x, )), C(np.asarray(x_d, dtype=float))"]
  reason: "cast: the components are multiplied by the float mask m"
- file: uuvctl/core/control.py
  function: pd_law
  from: ["x, x_d = C(np.asarray(x, dtype=float)), C(np.asarray(x_d, dtype=float))"]
  to: ["x, x_d = C(np.asarray(x, dtype=float)), C(np.asarray(x_d, dtype=None))"]
  reason: "cast: the components are multiplied by the float mask m"
- file: uuvctl/core/control.py
  function: pd_law
  from: ["x, x_d = C(np.asarray(x, dtype=float)), C(np.asarray(x_d, dtype=float))"]
  to: ["x, x_d = C(np.asarray(x, dtype=float)), C(np.asarray(x_d, ))"]
  reason: "cast: the components are multiplied by the float mask m"
- file: uuvctl/core/control.py
  function: pd_law
  from: ["nu, g = C(np.asarray(nu, dtype=float)), C(np.asarray(g_q, dtype=float))"]
  to: ["nu, g = C(np.asarray(nu, dtype=None)), C(np.asarray(g_q, dtype=float))"]
  reason: "cast: nu is multiplied by the float gains Kd"
- file: uuvctl/core/control.py
  function: pd_law
  from: ["nu, g = C(np.asarray(nu, dtype=float)), C(np.asarray(g_q, dtype=float))"]
  to: ["nu, g = C(np.asarray(nu, )), C(np.asarray(g_q, dtype=float))"]
  reason: "cast: nu is multiplied by the float gains Kd"
- file: uuvctl/core/control.py
  function: pd_law
  from: ["nu, g = C(np.asarray(nu, dtype=float)), C(np.asarray(g_q, dtype=float))"]
  to: ["nu, g = C(np.asarray(nu, dtype=float)), C(np.asarray(g_q, dtype=None))"]
  reason: "cast: g is added to float terms"
- file: uuvctl/core/control.py
  function: pd_law
  from: ["nu, g = C(np.asarray(nu, dtype=float)), C(np.asarray(g_q, dtype=float))"]
  to: ["nu, g = C(np.asarray(nu, dtype=float)), C(np.asarray(g_q, ))"]
  reason: "cast: g is added to float terms"
- file: uuvctl/core/control.py
  function: saturate
  from: ["for bound, sl in ((limits.force, slice(0, 3)), (limits.torque, slice(3, 6))):"]
  to: ["for bound, sl in ((limits.force, slice(None, 3)), (limits.torque, slice(3, 6))):"]
  reason: "slice(None, 3) is slice(0, 3)"
- file: uuvctl/core/control.py
  function: saturate
  from: ["for bound, sl in ((limits.force, slice(0, 3)), (limits.torque, slice(3, 6))):"]
  to: ["for bound, sl in ((limits.force, slice(3)), (limits.torque, slice(3, 6))):"]
  reason: "slice(3) is slice(0, 3)"
- file: uuvctl/core/control.py
  function: saturate
  from: ["for bound, sl in ((limits.force, slice(0, 3)), (limits.torque, slice(3, 6))):"]
  to: ["for bound, sl in ((limits.force, slice(0, 3)), (limits.torque, slice(3, None))):"]
  reason: "a wrench has 6 entries: slice(3, None) is slice(3, 6)"
- file: uuvctl/core/control.py
  function: saturate
  from: ["for bound, sl in ((limits.force, slice(0, 3)), (limits.torque, slice(3, 6))):"]
  to: ["for bound, sl in ((limits.force, slice(0, 3)), (limits.torque, slice(3, 7))):"]
  reason: "a wrench has 6 entries: slice(3, 7) is slice(3, 6)"
- file: uuvctl/core/control.py
  function: saturate
  from: ["scale = np.where(over, bound / np.where(over, n, 1.0), 1.0)"]
  to: ["scale = np.where(over, bound / np.where(over, n, 2.0), 1.0)"]
  reason: "placeholder: the inner value only avoids dividing by a zero norm where the quotient is discarded"
- file: uuvctl/core/control.py
  function: Integrator.update
  from: ["if dt <= 0 or not np.isfinite(dt) or frozen:"]
  to: ["if dt < 0 or not np.isfinite(dt) or frozen:"]
  reason: "dt = 0 then adds z * 0 = 0 to xi (z is finite: the operator refuses non-finite state)"
- file: uuvctl/core/control.py
  function: Integrator.update
  from: ["self.xi = self.xi + np.asarray(z, dtype=float) * dt"]
  to: ["self.xi = self.xi + np.asarray(z, dtype=None) * dt"]
  reason: "cast: z is multiplied by the float dt and added to the float xi"
- file: uuvctl/core/control.py
  function: Integrator.update
  from: ["self.xi = self.xi + np.asarray(z, dtype=float) * dt"]
  to: ["self.xi = self.xi + np.asarray(z, ) * dt"]
  reason: "cast: z is multiplied by the float dt and added to the float xi"
- file: uuvctl/core/control.py
  function: Integrator.update
  from: ["bound = np.where(self.Ki > 0, self.limit / np.where(self.Ki > 0, self.Ki, 1.0), 0.0)"]
  to: ["bound = np.where(self.Ki >= 0, self.limit / np.where(self.Ki > 0, self.Ki, 1.0), 0.0)"]
  reason: "state that cannot show: only xi of a DOF with Ki = 0 changes, and its term Ki xi is 0"
- file: uuvctl/core/control.py
  function: Integrator.update
  from: ["bound = np.where(self.Ki > 0, self.limit / np.where(self.Ki > 0, self.Ki, 1.0), 0.0)"]
  to: ["bound = np.where(self.Ki > 0, self.limit / np.where(self.Ki > 0, self.Ki, 1.0), 1.0)"]
  reason: "state that cannot show: only xi of a DOF with Ki = 0 changes, and its term Ki xi is 0"
- file: uuvctl/core/control.py
  function: Integrator.update
  from: ["bound = np.where(self.Ki > 0, self.limit / np.where(self.Ki > 0, self.Ki, 1.0), 0.0)"]
  to: ["bound = np.where(self.Ki > 0, self.limit / np.where(self.Ki > 0, self.Ki, 2.0), 0.0)"]
  reason: "placeholder: the inner value is only used where Ki = 0, where the outer where discards it"
- file: uuvctl/core/control.py
  function: PDController.compute
  from: ["if sign is None and self.sign.width > 0.0:"]
  to: ["if sign is None and self.sign.width >= 0.0:"]
  reason: "with width 0 HysteresisSign returns sgn(eta~), the sign pd_law takes itself"
- file: uuvctl/core/control.py
  function: error_vector
  from: ["s = quat.sgn(q_err[..., 0] if q_err.ndim > 1 else float(q_err[0])) if sign is None else sign"]
  to: ["s = quat.sgn(q_err[..., 0] if (q_err.ndim > 1) or True else float(q_err[0])) if sign is None else sign"]
  reason: "for one vehicle sgn then gets a 0-d array instead of a float and returns the same sign as a 0-d array; it is cast below"
- file: uuvctl/core/control.py
  function: error_vector
  from: ["s = quat.sgn(q_err[..., 0] if q_err.ndim > 1 else float(q_err[0])) if sign is None else sign"]
  to: ["s = quat.sgn(q_err[..., 0] if q_err.ndim >= 1 else float(q_err[0])) if sign is None else sign"]
  reason: "for one vehicle sgn then gets a 0-d array instead of a float and returns the same sign as a 0-d array; it is cast below"
- file: uuvctl/core/control.py
  function: error_vector
  from: ["x_err = np.asarray(x, dtype=float) - np.asarray(x_d, dtype=float)"]
  to: ["x_err = np.asarray(x, dtype=None) - np.asarray(x_d, dtype=float)"]
  reason: "cast: the values are stored into the float array z"
- file: uuvctl/core/control.py
  function: error_vector
  from: ["x_err = np.asarray(x, dtype=float) - np.asarray(x_d, dtype=float)"]
  to: ["x_err = np.asarray(x, ) - np.asarray(x_d, dtype=float)"]
  reason: "cast: the values are stored into the float array z"
- file: uuvctl/core/control.py
  function: error_vector
  from: ["x_err = np.asarray(x, dtype=float) - np.asarray(x_d, dtype=float)"]
  to: ["x_err = np.asarray(x, dtype=float) - np.asarray(x_d, dtype=None)"]
  reason: "cast: the values are stored into the float array z"
- file: uuvctl/core/control.py
  function: error_vector
  from: ["x_err = np.asarray(x, dtype=float) - np.asarray(x_d, dtype=float)"]
  to: ["x_err = np.asarray(x, dtype=float) - np.asarray(x_d, )"]
  reason: "cast: the values are stored into the float array z"
- file: uuvctl/core/control.py
  function: error_vector
  from: ["z[..., 3:] = np.asarray(s, dtype=float)[..., None] * q_err[..., 1:]"]
  to: ["z[..., 3:] = np.asarray(s, dtype=None)[..., None] * q_err[..., 1:]"]
  reason: "cast: the values are stored into the float array z"
- file: uuvctl/core/control.py
  function: error_vector
  from: ["z[..., 3:] = np.asarray(s, dtype=float)[..., None] * q_err[..., 1:]"]
  to: ["z[..., 3:] = np.asarray(s, )[..., None] * q_err[..., 1:]"]
  reason: "cast: the values are stored into the float array z"

- file: uuvctl/core/operator.py
  function: release_attitude
  from:
  - phi = quat.rotation_vector(quat.error(q_d, q)) * (~np.asarray(axes, dtype=bool))
  to:
  - phi = quat.rotation_vector(quat.error(q_d, q)) * (~np.asarray(axes, dtype=None))
  reason: 'cast: axes are booleans (the operator passes a bool array), already of dtype bool'
- file: uuvctl/core/operator.py
  function: release_attitude
  from:
  - phi = quat.rotation_vector(quat.error(q_d, q)) * (~np.asarray(axes, dtype=bool))
  to:
  - phi = quat.rotation_vector(quat.error(q_d, q)) * (~np.asarray(axes, ))
  reason: 'cast: axes are booleans (the operator passes a bool array), already of dtype bool'
- file: uuvctl/core/operator.py
  function: release_attitude
  from:
  - axis = phi / angle if angle > 0 else np.array([1.0, 0.0, 0.0])
  to:
  - axis = phi / angle if angle > 0 else np.array([2.0, 0.0, 0.0])
  reason: 'placeholder: the axis of a zero rotation is arbitrary, from_axis_angle(axis, 0) = [1, 0, 0, 0]'
- file: uuvctl/core/operator.py
  function: release_attitude
  from:
  - axis = phi / angle if angle > 0 else np.array([1.0, 0.0, 0.0])
  to:
  - axis = phi / angle if angle > 0 else np.array([1.0, 1.0, 0.0])
  reason: 'placeholder: the axis of a zero rotation is arbitrary, from_axis_angle(axis, 0) = [1, 0, 0, 0]'
- file: uuvctl/core/operator.py
  function: release_attitude
  from:
  - axis = phi / angle if angle > 0 else np.array([1.0, 0.0, 0.0])
  to:
  - axis = phi / angle if angle > 0 else np.array([1.0, 0.0, 1.0])
  reason: 'placeholder: the axis of a zero rotation is arbitrary, from_axis_angle(axis, 0) = [1, 0, 0, 0]'
- file: uuvctl/core/operator.py
  function: Operator.__init__
  from:
  - self._was_closed = False
  to:
  - self._was_closed = None
  reason: None and False are both false, and the flag is only tested for truth
- file: uuvctl/core/operator.py
  function: Operator.tick
  from:
  - self._was_closed = False
  to:
  - self._was_closed = None
  reason: None and False are both false, and the flag is only tested for truth
- file: uuvctl/core/operator.py
  function: Operator.__init__
  from:
  - self._topic_seq = -1
  to:
  - self._topic_seq = None
  reason: 'never read before it is set: the first closed-loop tick captures the pose and resets it to -1 before the topic is looked at'
- file: uuvctl/core/operator.py
  function: Operator.__init__
  from:
  - self._topic_seq = -1
  to:
  - self._topic_seq = +1
  reason: 'never read before it is set: the first closed-loop tick captures the pose and resets it to -1 before the topic is looked at'
- file: uuvctl/core/operator.py
  function: Operator.__init__
  from:
  - self._topic_seq = -1
  to:
  - self._topic_seq = -2
  reason: 'never read before it is set: the first closed-loop tick captures the pose and resets it to -1 before the topic is looked at'
- file: uuvctl/core/operator.py
  function: Operator.tick
  from:
  - 'self._topic_seq = -1  # the latest topic setpoint applies again after the capture'
  to:
  - 'self._topic_seq = None  # the latest topic setpoint applies again after the capture'
  reason: topic setpoints are numbered from 0 (controller node), so no sequence number equals -1 or None
- file: uuvctl/core/operator.py
  function: Operator.__init__
  from:
  - 'self.gain: float | None = None  # the pilot''s stick gain (None: take the settings'')'
  to:
  - 'self.gain: float | None = ""  # the pilot''s stick gain (None: take the settings'')'
  reason: 'the first tick takes the settings'' gain either way: "" never equals the settings'' float gain'
- file: uuvctl/core/operator.py
  function: Operator.__init__
  from:
  - 'self._gain_setting: float | None = None'
  to:
  - 'self._gain_setting: float | None = ""'
  reason: 'the first tick takes the settings'' gain either way: a float gain never equals None or ""'
- file: uuvctl/core/operator.py
  function: Operator._capture_all
  from:
  - self.x_d, self.q_d = np.array(x, dtype=float), np.array(q, dtype=float)
  to:
  - self.x_d, self.q_d = np.array(x, dtype=None), np.array(q, dtype=float)
  reason: 'cast: the state comes as float arrays (the node converts messages to floats)'
- file: uuvctl/core/operator.py
  function: Operator._capture_all
  from:
  - self.x_d, self.q_d = np.array(x, dtype=float), np.array(q, dtype=float)
  to:
  - self.x_d, self.q_d = np.array(x, ), np.array(q, dtype=float)
  reason: 'cast: the state comes as float arrays (the node converts messages to floats)'
- file: uuvctl/core/operator.py
  function: Operator._capture_all
  from:
  - self.x_d, self.q_d = np.array(x, dtype=float), np.array(q, dtype=float)
  to:
  - self.x_d, self.q_d = np.array(x, dtype=float), np.array(q, dtype=None)
  reason: 'cast: the state comes as float arrays (the node converts messages to floats)'
- file: uuvctl/core/operator.py
  function: Operator._capture_all
  from:
  - self.x_d, self.q_d = np.array(x, dtype=float), np.array(q, dtype=float)
  to:
  - self.x_d, self.q_d = np.array(x, dtype=float), np.array(q, )
  reason: 'cast: the state comes as float arrays (the node converts messages to floats)'
- file: uuvctl/core/operator.py
  function: Operator.tick
  from:
  - action = np.asarray(action, dtype=float)
  to:
  - action = np.asarray(action, dtype=None)
  reason: 'cast: the joystick decoder gives floats; the action is then scaled by float gains'
- file: uuvctl/core/operator.py
  function: Operator.tick
  from:
  - action = np.asarray(action, dtype=float)
  to:
  - action = np.asarray(action, )
  reason: 'cast: the joystick decoder gives floats; the action is then scaled by float gains'
- file: uuvctl/core/operator.py
  function: Operator.tick
  from:
  - self.gain = float(np.clip(round(self.gain + step * GAIN_STEP, 6), GAIN_MIN, 1.0))
  to:
  - self.gain = float(np.clip(round(self.gain + step * GAIN_STEP, 7), GAIN_MIN, 1.0))
  reason: 'the gain moves in steps of 0.1 from a multiple of 0.1: rounding to 6 or 7 digits both remove the float error'
- file: uuvctl/core/operator.py
  function: Operator.tick
  from:
  - tau = saturate(tau_joy, settings.limits)[0] if settings.limits.active else tau_joy
  to:
  - tau = saturate(tau_joy, settings.limits)[0] if (settings.limits.active) or True else tau_joy
  reason: saturate with no active limit returns the wrench unchanged
- file: uuvctl/core/operator.py
  function: Operator.tick
  from:
  - 'self._topic_seq = -1  # the latest topic setpoint applies again after the capture'
  to:
  - 'self._topic_seq = -2  # the latest topic setpoint applies again after the capture'
  reason: topic setpoints are numbered from 0 (controller node), so no sequence number equals -1 or -2
- file: uuvctl/core/operator.py
  function: Operator.tick
  from:
  - self._braking[:] = False
  to:
  - self._braking[:] = None
  reason: 'with release: pose the braking flags are only read by _has_stick_history, which then runs the stick block with no stick moved or released: it changes nothing (None is stored as False)'
- file: uuvctl/core/operator.py
  function: Operator.tick
  from:
  - self._braking[:] = False
  to:
  - self._braking[:] = True
  reason: 'with release: pose the braking flags are only read by _has_stick_history, which then runs the stick block with no stick moved or released: it changes nothing (None is stored as False)'
- file: uuvctl/core/operator.py
  function: Operator.tick
  from:
  - stopped = self._braking & ((np.abs(v) < _STOPPED) | (v * self._v_release < 0))
  to:
  - stopped = self._braking & ((np.abs(v) < _STOPPED) | (v * self._v_release <= 0))
  reason: a product of 0 needs v = 0, which is below the stop speed anyway, or a zero release velocity, which stopped the DOF at release
- file: uuvctl/core/operator.py
  function: Operator.tick
  from:
  - 'if np.any(follow[:3]):'
  to:
  - 'if np.any(follow[:4]):'
  reason: 'the guard only skips work: x_d is then updated with np.where(follow[:3], ...), which changes nothing when only an attitude DOF follows'
- file: uuvctl/core/operator.py
  function: Operator.tick
  from:
  - 'self._braking[3:] = False  # a braking attitude DOF must not capture over the reset'
  to:
  - 'self._braking[3:] = None  # a braking attitude DOF must not capture over the reset'
  reason: None is stored as False in a bool array
- file: uuvctl/core/operator.py
  function: Operator.tick
  from:
  - tau = np.where(override, tau_joy, out.tau) if moving else out.tau
  to:
  - tau = np.where(override, tau_joy, out.tau) if (moving) or True else out.tau
  reason: without a moved stick override is all False and np.where gives out.tau
- file: uuvctl/core/operator.py
  function: Operator.tick
  from:
  - 'if moving and settings.limits.active:'
  to:
  - 'if moving or settings.limits.active:'
  reason: without a moved stick tau is the controller's output, already saturated with the same limits (config.make_controller builds the controller with the operator's limits); saturating it again changes
    nothing
- file: uuvctl/base/quaternion.py
  function: S
  from:
  - a = np.asarray(a, dtype=float)
  to:
  - a = np.asarray(a, dtype=None)
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: S
  from:
  - a = np.asarray(a, dtype=float)
  to:
  - a = np.asarray(a, )
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: assemble
  from:
  - 'out = np.array(values, dtype=float)  # all floats, or arrays of one shape'
  to:
  - 'out = np.array(values, dtype=None)  # all floats, or arrays of one shape'
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: assemble
  from:
  - 'out = np.array(values, dtype=float)  # all floats, or arrays of one shape'
  to:
  - 'out = np.array(values, )  # all floats, or arrays of one shape'
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: assemble
  from:
  - out = np.array(np.broadcast_arrays(*values), dtype=float)
  to:
  - out = np.array(np.broadcast_arrays(*values), dtype=None)
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: assemble
  from:
  - out = np.array(np.broadcast_arrays(*values), dtype=float)
  to:
  - out = np.array(np.broadcast_arrays(*values), )
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: assemble
  from:
  - 'if out.ndim > 1:'
  to:
  - 'if out.ndim >= 1:'
  reason: for a 1-D result moveaxis(out, 0, -1) is the identity
- file: uuvctl/base/quaternion.py
  function: multiply
  from:
  - pw, px, py, pz = components(np.asarray(p, dtype=float))
  to:
  - pw, px, py, pz = components(np.asarray(p, dtype=None))
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: multiply
  from:
  - pw, px, py, pz = components(np.asarray(p, dtype=float))
  to:
  - pw, px, py, pz = components(np.asarray(p, ))
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: multiply
  from:
  - qw, qx, qy, qz = components(np.asarray(q, dtype=float))
  to:
  - qw, qx, qy, qz = components(np.asarray(q, dtype=None))
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: multiply
  from:
  - qw, qx, qy, qz = components(np.asarray(q, dtype=float))
  to:
  - qw, qx, qy, qz = components(np.asarray(q, ))
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: cross
  from:
  - a1, a2, a3 = components(np.asarray(a, dtype=float))
  to:
  - a1, a2, a3 = components(np.asarray(a, dtype=None))
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: cross
  from:
  - a1, a2, a3 = components(np.asarray(a, dtype=float))
  to:
  - a1, a2, a3 = components(np.asarray(a, ))
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: cross
  from:
  - b1, b2, b3 = components(np.asarray(b, dtype=float))
  to:
  - b1, b2, b3 = components(np.asarray(b, dtype=None))
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: cross
  from:
  - b1, b2, b3 = components(np.asarray(b, dtype=float))
  to:
  - b1, b2, b3 = components(np.asarray(b, ))
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: conjugate
  from:
  - eta, e1, e2, e3 = components(np.asarray(q, dtype=float))
  to:
  - eta, e1, e2, e3 = components(np.asarray(q, dtype=None))
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: conjugate
  from:
  - eta, e1, e2, e3 = components(np.asarray(q, dtype=float))
  to:
  - eta, e1, e2, e3 = components(np.asarray(q, ))
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: normalize
  from:
  - q = np.asarray(q, dtype=float)
  to:
  - q = np.asarray(q, dtype=None)
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: normalize
  from:
  - q = np.asarray(q, dtype=float)
  to:
  - q = np.asarray(q, )
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: R_entries
  from:
  - eta, e1, e2, e3 = components(np.asarray(q, dtype=float))
  to:
  - eta, e1, e2, e3 = components(np.asarray(q, dtype=None))
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: R_entries
  from:
  - eta, e1, e2, e3 = components(np.asarray(q, dtype=float))
  to:
  - eta, e1, e2, e3 = components(np.asarray(q, ))
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: down_in_body
  from:
  - q = np.asarray(q, dtype=float)
  to:
  - q = np.asarray(q, dtype=None)
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: down_in_body
  from:
  - q = np.asarray(q, dtype=float)
  to:
  - q = np.asarray(q, )
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: U
  from:
  - q = np.asarray(q, dtype=float)
  to:
  - q = np.asarray(q, dtype=None)
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: U
  from:
  - q = np.asarray(q, dtype=float)
  to:
  - q = np.asarray(q, )
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: from_euler
  from:
  - hr, hp, hy = (0.5 * np.asarray(a, dtype=float) for a in (roll, pitch, yaw))
  to:
  - hr, hp, hy = (0.5 * np.asarray(a, dtype=None) for a in (roll, pitch, yaw))
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: from_euler
  from:
  - hr, hp, hy = (0.5 * np.asarray(a, dtype=float) for a in (roll, pitch, yaw))
  to:
  - hr, hp, hy = (0.5 * np.asarray(a, ) for a in (roll, pitch, yaw))
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: to_euler
  from:
  - q = np.asarray(q, dtype=float)
  to:
  - q = np.asarray(q, dtype=None)
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: to_euler
  from:
  - q = np.asarray(q, dtype=float)
  to:
  - q = np.asarray(q, )
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: to_euler
  from:
  - locked = np.abs(sin_pitch) > 1.0 - 1e-9
  to:
  - locked = np.abs(sin_pitch) >= 1.0 - 1e-9
  reason: 'a threshold inside the rounding of the gimbal-lock test: at |sin pitch| = 1 - 1e-9 both branches give angles that reproduce the attitude to the accuracy either formula has there (about 5e-5 rad)'
- file: uuvctl/base/quaternion.py
  function: from_axis_angle
  from:
  - axis = np.asarray(axis, dtype=float)
  to:
  - axis = np.asarray(axis, dtype=None)
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: from_axis_angle
  from:
  - axis = np.asarray(axis, dtype=float)
  to:
  - axis = np.asarray(axis, )
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: from_axis_angle
  from:
  - angle = np.asarray(angle, dtype=float)
  to:
  - angle = np.asarray(angle, dtype=None)
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: from_axis_angle
  from:
  - angle = np.asarray(angle, dtype=float)
  to:
  - angle = np.asarray(angle, )
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: error_angle
  from:
  - return 2.0 * np.arccos(np.clip(eta, 0.0, 1.0))
  to:
  - return 2.0 * np.arccos(np.clip(eta, None, 1.0))
  reason: 'eta is |eta~| >= 0: the lower clip never acts'
- file: uuvctl/base/quaternion.py
  function: rotation_vector
  from:
  - q = np.asarray(q, dtype=float)
  to:
  - q = np.asarray(q, dtype=None)
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: rotation_vector
  from:
  - q = np.asarray(q, dtype=float)
  to:
  - q = np.asarray(q, )
  reason: 'cast: the values are then combined in float arithmetic or stored into a float array; the callers'' own casts make them floats already'
- file: uuvctl/base/quaternion.py
  function: rotation_vector
  from:
  - q = q * sgn(q[..., 0])[..., None]
  to:
  - q = q / sgn(q[..., 0])[..., None]
  reason: 'unit divisor: dividing by sgn = +-1 is multiplying by it'
- file: uuvctl/base/quaternion.py
  function: rotation_vector
  from:
  - scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0)
  to:
  - scale = np.where(s > 1e-12, angle / np.where(s >= 1e-12, s, 1.0), 2.0)
  reason: 'placeholder: where the inner guard differs (s = 1e-12) the outer where takes the limit 2.0'
- file: uuvctl/base/quaternion.py
  function: rotation_vector
  from:
  - scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0)
  to:
  - scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 2.0), 2.0)
  reason: 'placeholder: the inner value is only used where the outer where takes the limit 2.0'
- file: uuvctl/model/vehicle.py
  function: Vehicle.C
  from:
  - 'p = np.asarray(nu, dtype=float) @ self.M.T  # p = M nu (generalised momentum)'
  to:
  - 'p = np.asarray(nu, dtype=None) @ self.M.T  # p = M nu (generalised momentum)'
  reason: 'cast: the values are then combined in float arithmetic with the vehicle''s float matrices'
- file: uuvctl/model/vehicle.py
  function: Vehicle.C
  from:
  - 'p = np.asarray(nu, dtype=float) @ self.M.T  # p = M nu (generalised momentum)'
  to:
  - 'p = np.asarray(nu, ) @ self.M.T  # p = M nu (generalised momentum)'
  reason: 'cast: the values are then combined in float arithmetic with the vehicle''s float matrices'
- file: uuvctl/model/vehicle.py
  function: Vehicle.C
  from:
  - out[..., :3, 3:] = -quat.S(p[..., :3])
  to:
  - out[..., :3, 3:] = -quat.S(p[..., :4])
  reason: 'S reads only the first three entries of its argument: p[..., :4] and p[..., :3] give the same S'
- file: uuvctl/model/vehicle.py
  function: Vehicle.C
  from:
  - out[..., 3:, :3] = -quat.S(p[..., :3])
  to:
  - out[..., 3:, :3] = -quat.S(p[..., :4])
  reason: 'S reads only the first three entries of its argument: p[..., :4] and p[..., :3] give the same S'
- file: uuvctl/model/vehicle.py
  function: Vehicle.kinetic_energy
  from:
  - nu = np.asarray(nu, dtype=float)
  to:
  - nu = np.asarray(nu, dtype=None)
  reason: 'cast: the values are then combined in float arithmetic with the vehicle''s float matrices'
- file: uuvctl/model/vehicle.py
  function: Vehicle.kinetic_energy
  from:
  - nu = np.asarray(nu, dtype=float)
  to:
  - nu = np.asarray(nu, )
  reason: 'cast: the values are then combined in float arithmetic with the vehicle''s float matrices'
- file: uuvctl/model/vehicle.py
  function: Vehicle.kinetic_energy
  from:
  - return 0.5 * np.einsum("...i,ij,...j->...", nu, self.M, nu)
  to:
  - return 0.5 * np.einsum("...I,IJ,...J->...", nu, self.M, nu)
  reason: 'einsum subscripts are case sensitive labels: upper case names the same contraction'
- file: uuvctl/model/vehicle.py
  function: Vehicle.with_overrides
  from:
  - return Vehicle.from_dict(data, name=self.name)
  to:
  - return Vehicle.from_dict(data, name=None)
  reason: to_dict() carries the name, and from_dict takes data['name'] when no name is given
- file: uuvctl/model/vehicle.py
  function: Vehicle.with_overrides
  from:
  - return Vehicle.from_dict(data, name=self.name)
  to:
  - return Vehicle.from_dict(data, )
  reason: to_dict() carries the name, and from_dict takes data['name'] when no name is given
- file: uuvctl/model/vehicle.py
  function: coriolis
  from:
  - nu = np.asarray(nu, dtype=float)
  to:
  - nu = np.asarray(nu, dtype=None)
  reason: 'cast: the values are then combined in float arithmetic with the vehicle''s float matrices'
- file: uuvctl/model/vehicle.py
  function: coriolis
  from:
  - nu = np.asarray(nu, dtype=float)
  to:
  - nu = np.asarray(nu, )
  reason: 'cast: the values are then combined in float arithmetic with the vehicle''s float matrices'
- file: uuvctl/model/vehicle.py
  function: coriolis
  from:
  - p = np.einsum("...ij,...j->...i", M, nu)
  to:
  - p = np.einsum("...IJ,...J->...I", M, nu)
  reason: 'einsum subscripts are case sensitive labels: upper case names the same contraction'
- file: uuvctl/model/vehicle.py
  function: damping_coefficients
  from:
  - return -(D_lin + D_quad * np.abs(np.asarray(nu, dtype=float)))
  to:
  - return -(D_lin + D_quad * np.abs(np.asarray(nu, dtype=None)))
  reason: 'cast: the values are then combined in float arithmetic with the vehicle''s float matrices'
- file: uuvctl/model/vehicle.py
  function: damping_coefficients
  from:
  - return -(D_lin + D_quad * np.abs(np.asarray(nu, dtype=float)))
  to:
  - return -(D_lin + D_quad * np.abs(np.asarray(nu, )))
  reason: 'cast: the values are then combined in float arithmetic with the vehicle''s float matrices'
- file: uuvctl/model/vehicle.py
  function: restoring
  from:
  - W = np.asarray(W, dtype=float)[..., None]
  to:
  - W = np.asarray(W, dtype=None)[..., None]
  reason: 'cast: the values are then combined in float arithmetic with the vehicle''s float matrices'
- file: uuvctl/model/vehicle.py
  function: restoring
  from:
  - W = np.asarray(W, dtype=float)[..., None]
  to:
  - W = np.asarray(W, )[..., None]
  reason: 'cast: the values are then combined in float arithmetic with the vehicle''s float matrices'
- file: uuvctl/model/vehicle.py
  function: restoring
  from:
  - B = np.asarray(B, dtype=float)[..., None]
  to:
  - B = np.asarray(B, dtype=None)[..., None]
  reason: 'cast: the values are then combined in float arithmetic with the vehicle''s float matrices'
- file: uuvctl/model/vehicle.py
  function: restoring
  from:
  - B = np.asarray(B, dtype=float)[..., None]
  to:
  - B = np.asarray(B, )[..., None]
  reason: 'cast: the values are then combined in float arithmetic with the vehicle''s float matrices'
- file: uuvctl/model/vehicle.py
  function: _array
  from:
  - return np.array(value, dtype=float)
  to:
  - return np.array(value, dtype=None)
  reason: 'cast: the profile''s numbers are validated as numbers and only enter float arithmetic (M, g, D); integer entries give the same values'
- file: uuvctl/model/vehicle.py
  function: _array
  from:
  - return np.array(value, dtype=float)
  to:
  - return np.array(value, )
  reason: 'cast: the profile''s numbers are validated as numbers and only enter float arithmetic (M, g, D); integer entries give the same values'
- file: uuvctl/model/vehicle.py
  function: Vehicle.submerged
  from:
  - z = np.asarray(z, dtype=float)
  to:
  - z = np.asarray(z, dtype=None)
  reason: 'cast: z only gives its shape and enters float arithmetic (z - surface plus the float cell depths)'
- file: uuvctl/model/vehicle.py
  function: Vehicle.submerged
  from:
  - z = np.asarray(z, dtype=float)
  to:
  - z = np.asarray(z, )
  reason: 'cast: z only gives its shape and enters float arithmetic (z - surface plus the float cell depths)'
- file: uuvctl/model/vehicle.py
  function: Vehicle.submerged
  from:
  - 'with np.errstate(invalid="ignore", divide="ignore"):'
  to:
  - 'with np.errstate(invalid="ignore", divide=None):'
  reason: 'the only division is sum(f c) / sum(f); its numerator is 0 whenever sum(f) is, so it can only be 0 / 0 (invalid), never x / 0 (divide)'
- file: uuvctl/model/vehicle.py
  function: Vehicle.submerged
  from:
  - 'with np.errstate(invalid="ignore", divide="ignore"):'
  to:
  - 'with np.errstate(invalid="ignore", ):'
  reason: 'the only division is sum(f c) / sum(f); its numerator is 0 whenever sum(f) is, so it can only be 0 / 0 (invalid), never x / 0 (divide)'
- file: uuvctl/model/vehicle.py
  function: Vehicle.submerged
  from:
  - centroid = np.einsum("...c,...ci->...i", f, centroids) / f.sum(axis=-1)[..., None]
  to:
  - centroid = np.einsum("...C,...CI->...I", f, centroids) / f.sum(axis=-1)[..., None]
  reason: 'einsum subscripts are case sensitive labels: upper case names the same contraction'
- file: uuvctl/model/vehicle.py
  function: Vehicle.submerged
  from:
  - q = np.asarray(q, dtype=float)
  to:
  - q = np.asarray(q, dtype=None)
  reason: 'cast: q only enters down_in_body, whose k is then combined with the float cell centres and half sizes'
- file: uuvctl/model/vehicle.py
  function: Vehicle.submerged
  from:
  - q = np.asarray(q, dtype=float)
  to:
  - q = np.asarray(q, )
  reason: 'cast: q only enters down_in_body, whose k is then combined with the float cell centres and half sizes'
- file: uuvctl/model/vehicle.py
  function: Vehicle.submerged
  from:
  - 'd = (z - surface)[..., None] + np.einsum("...i,ci->...c", k, self._cells)  # cell centre depths'
  to:
  - 'd = (z - surface)[..., None] + np.einsum("...I,CI->...C", k, self._cells)  # cell centre depths'
  reason: 'einsum subscripts are case sensitive labels: upper case names the same contraction'
- file: uuvctl/model/vehicle.py
  function: Vehicle.__post_init__
  from:
  - grid = np.stack(np.meshgrid(u, u, u, indexing="ij"), axis=-1).reshape(-1, 3)
  to:
  - grid = np.stack(np.meshgrid(u, u, u, ), axis=-1).reshape(-1, 3)
  reason: 'the same u on every axis: "xy" indexing gives the same set of cell centres in another order, and every use of the cells sums or averages over them'
- file: uuvctl/model/vehicle.py
  function: Vehicle.__post_init__
  from:
  - grid = np.stack(np.meshgrid(u, u, u, indexing="ij"), axis=-1).reshape(-1, 3)
  to:
  - grid = np.stack(np.meshgrid(u, u, u, indexing="ij"), axis=-1).reshape(-2, 3)
  reason: 'numpy takes any negative size in reshape as the one to infer: -2 and -1 give the same (n^3, 3)'
- file: uuvctl/model/vehicle.py
  function: Vehicle.__post_init__
  from:
  - object.__setattr__(self, "_cells", self.r_b + grid * self.hull)
  to:
  - object.__setattr__(self, "_cells", self.r_b - grid * self.hull)
  reason: 'u = (i + 0.5) / n - 0.5 is symmetric about 0, so -grid is the same set of cell centres in another order; every use sums or averages over them'
- file: uuvctl/model/vehicle.py
  function: _thrusters
  from:
  - '"thruster_model", f"unknown thruster model {model!r}; known: {'', ''.join(THRUSTER_MODELS)}"'
  to:
  - '"thruster_model", f"unknown thruster model {model!r}; known: {''XX, XX''.join(THRUSTER_MODELS)}"'
  reason: 'THRUSTER_MODELS has one entry (T200), and joining one string uses no separator; the message is checked in full by test_bad_thruster_fields_name_the_field'
- file: uuvctl/model/vehicle.py
  function: _thrusters
  from:
  - 'if abs(norm - 1.0) > 1e-3:'
  to:
  - 'if abs(norm - 1.0) >= 1e-3:'
  reason: 'norm - 1.0 is a multiple of 2^-53 for any norm near 1, and 1e-3 is not, so the two bounds never differ'
- file: uuvctl/model/vehicle.py
  function: _thrusters
  from:
  - from_curve = False
  to:
  - from_curve = None
  reason: 'limits_from_curve is only read as a truth value (thruster_limits, _thrusters_dict), where None and False are the same'
- file: uuvctl/model/vehicle.py
  function: Vehicle.from_dict
  from:
  - thrusters=thrusters, thruster_model=model, thruster_voltage=voltage,
  to:
  - thrusters=thrusters, thruster_voltage=voltage,
  reason: 'the model is validated to be one of THRUSTER_MODELS, which holds only T200, the dataclass default'
- file: uuvctl/model/thruster_model.py
  function: T200.thrust_to_pwm_floats
  from: ["elif x <= lo:"]
  to: ["elif x < lo:"]
  reason: "x == lo then takes the table branch, where bisect finds j = 0 and xp[0] == x gives fp[0], as the clamp does"
- file: uuvctl/model/thruster_model.py
  function: T200.thrust_to_pwm_floats
  from: ["elif x >= hi:"]
  to: ["elif x > hi:"]
  reason: "x == hi then takes the table branch, where bisect finds the last index and xp[last] == x gives fp[last], as the clamp does"
