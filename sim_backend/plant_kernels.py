"""The plant's compiled steps (numba): the ideal rows' exact step of eq. (1), the setpoints' delay
rings, the boat's deck, and each profile row's velocity loop (``_profile_steps``).

``_profile_steps`` is one long function on purpose: it integrates a row's whole loop (shaper,
position reference, PI(D), tilt limit and lag, drag, the vertical laws, the land detector) over
many physics steps with the state in registers; split into functions over the same scalars it
would pass two dozen of them in and out at every step of every row (docs/performance.md: the
plant is most of a mock tick). The comments mark its stages.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sim_backend.laws import (
    _AD,
    _CLIMB,
    _CRUISE,
    _DESCEND,
    _GROUND,
    _GROUND_S,
    _HOLD,
    _INTEGRAL,
    _LAND_ELAPSED,
    _LAND_V0,
    _LAST_POS,
    _LAST_V,
    _LIMIT,
    _ON_GROUND_S,
    _P_OWN,
    _P_REF,
    _THRUST,
    _V,
    _VD,
    _VELOCITY,
    INTEGRAL_MAX,
)

# One column of a row's state past sim_backend.laws' eleven: the D term's low-passed acceleration.
_D_ACCEL = 11
STATE_COLUMNS = 12


@numba.njit(cache=True, nogil=True)
def _ideal_rows(
    h, drift_x, drift_y, rows, law, setpoint, max_speed, climb_rate, descent_rate, cruise, tracking, track_p,
    track_v, target_altitude, position, velocity, ground_velocity, on_ground, touched_down, landed, just_landed,
):  # fmt: skip
    """One exact step of h s for the ideal ``rows``: p' = u + xi (eq. 1), the drift (wind
    displacement) spread over the step, per motion law; speeds capped at each row's top speed.
    Writes the plant's arrays in place; ``just_landed`` is who touched down descending (an ideal
    land detector fires at once), and whether anyone did is returned. The usual tick (every
    row flying on velocity, none tracking) clamps only below the ground, as it always has."""
    n = law.shape[0]
    usual = True
    for i in range(n):
        if not rows[i] or law[i] != _VELOCITY or tracking[i]:
            usual = False
            break
    wind_x, wind_y = drift_x / h, drift_y / h
    anyone = False
    for i in range(n):
        just_landed[i] = False
        if not rows[i]:
            continue
        mode = law[i]
        z = position[i, 2]
        vx = vy = vz = 0.0
        if mode == _VELOCITY:
            vx, vy, vz = setpoint[i, 0], setpoint[i, 1], setpoint[i, 2]
            speed = math.hypot(vx, vy)
            if speed > max_speed[i]:
                scale = max_speed[i] / speed
                vx, vy = vx * scale, vy * scale
        elif mode == _CLIMB:
            vz = min(max((target_altitude[i] - z) / h, -climb_rate[i]), climb_rate[i])
        elif mode == _HOLD:
            vz = min(max(target_altitude[i] - z, -1.0), 1.0)
        elif mode == _DESCEND:
            vz = max(-descent_rate[i], -z / h)
        elif mode == _CRUISE:
            vx, vy, vz = cruise[i, 0], cruise[i, 1], cruise[i, 2]
        tracked = tracking[i] and mode != _GROUND
        if tracked:
            vx, vy = track_v[i].real, track_v[i].imag
        gx, gy = vx, vy
        if mode != _GROUND and mode != _CRUISE:
            gx, gy = vx + wind_x, vy + wind_y
        velocity[i, 0], velocity[i, 1], velocity[i, 2] = vx, vy, vz
        ground_velocity[i, 0], ground_velocity[i, 1], ground_velocity[i, 2] = gx, gy, vz
        position[i, 0] += gx * h
        position[i, 1] += gy * h
        position[i, 2] += vz * h
        if usual:
            position[i, 2] = max(position[i, 2], 0.0)
            continue
        if tracked:  # exactly over the target
            target = track_p[i] + track_v[i] * h
            position[i, 0], position[i, 1] = target.real, target.imag
            track_p[i] = target
        below = position[i, 2] <= 1e-9 and mode != _CRUISE
        if below:
            position[i, 2] = 0.0
        on_ground[i] = below
        if below and mode == _DESCEND:
            touched_down[i] = landed[i] = just_landed[i] = True
            anyone = True
    return anyone


@numba.njit(cache=True, nogil=True)
def _push_setpoints(
    rows, velocity, now, gain, top_climb, deadband, law, position, target_altitude, delay, setpoint, due, queued,
    head, length,
):  # fmt: skip
    """VehiclePlant.command_velocities: for each of ``rows`` on VELOCITY, its setpoint at once
    where it has no delay and nothing queued, else at the end of its ring, due ``delay`` after
    ``now``. False, and nothing sent, if a ring it needs is full."""
    size = due.shape[1]
    for r in range(rows.shape[0]):
        i = rows[r]
        if law[i] == _VELOCITY and (delay[i] > 0.0 or length[i] > 0) and length[i] >= size:
            return False
    for r in range(rows.shape[0]):
        i = rows[r]
        if law[i] != _VELOCITY:
            continue
        gap = target_altitude[i] - position[i, 2]
        climb = min(top_climb, max(-top_climb, gain * gap)) if abs(gap) > deadband else 0.0
        if delay[i] <= 0.0 and length[i] == 0:
            setpoint[i, 0], setpoint[i, 1], setpoint[i, 2] = velocity[r, 0], velocity[r, 1], climb
            continue
        slot = (head[i] + length[i]) % size
        due[i, slot] = now + delay[i]
        queued[i, slot, 0], queued[i, slot, 1], queued[i, slot, 2] = velocity[r, 0], velocity[r, 1], climb
        length[i] += 1
    return True


@numba.njit(cache=True, nogil=True)
def _onto_deck(aboard, law, deck, deck_velocity, tracking, track_p, track_v, surface_velocity):  # fmt: skip
    """VehiclePlant.onto_deck's arithmetic (track for those rising from or coming down onto it)."""
    for i in range(law.shape[0]):
        if not aboard[i]:
            surface_velocity[i, 0] = surface_velocity[i, 1] = 0.0
            continue
        surface_velocity[i, 0], surface_velocity[i, 1] = deck_velocity[0], deck_velocity[1]
        if law[i] == _CLIMB or law[i] == _DESCEND:
            tracking[i] = True
            track_p[i] = complex(deck[0], deck[1])
            track_v[i] = complex(deck_velocity[0], deck_velocity[1])


@numba.njit(cache=True, nogil=True)
def _ride_deck(aboard, law, on_ground, deck, position, state):  # fmt: skip
    """VehiclePlant.ride_deck's arithmetic (carry by the gap to the deck's point)."""
    for i in range(law.shape[0]):
        if aboard[i] and on_ground[i] and law[i] == _GROUND:
            dx, dy = deck[0] - position[i, 0], deck[1] - position[i, 1]
            position[i, 0] += dx
            position[i, 1] += dy
            state[i, _P_OWN] += complex(dx, dy)


@numba.njit(cache=True, nogil=True)
def _fall_due(i, t, setpoint, due, queued, head, length):  # fmt: skip
    """Row i's delayed setpoints due by time t take effect, in order: the last one is in effect."""
    size = due.shape[1]
    while length[i] > 0 and due[i, head[i]] <= t + 1e-9:
        setpoint[i, 0], setpoint[i, 1], setpoint[i, 2] = (
            queued[i, head[i], 0],
            queued[i, head[i], 1],
            queued[i, head[i], 2],
        )
        head[i] = (head[i] + 1) % size
        length[i] -= 1
    if length[i] == 0:
        head[i] = 0


@numba.njit(cache=True, nogil=True)
def _profile_steps(
    rows, h, now, steps, law_of, position, target_alt, tracking, track_p, track_v, on_ground, velocity,
    ground_velocity, lean_request, touched_down, setpoint, queue_due, queue_sp, queue_head, queue_len,
    surfaces, wind, numbers, state, clock,
):  # fmt: skip
    """Each row's velocity loop (sim_backend.profiles) over ``steps`` steps of h from clock time
    ``now``, compiled: the state (``state``, ``clock``) and the plant's arrays are updated in place,
    and each delayed setpoint takes effect at the step it falls due. Returns which rows' land
    detectors fired.

    Long on purpose: the whole loop of a row, over many physics steps, with its state in
    registers (this module's docstring says why it is not split)."""
    landed_out = np.zeros(law_of.size, np.bool_)
    for k in range(rows.size):
        i = rows[k]
        law = law_of[i]
        row = numbers[i]  # the profile's numbers (_Loop.numbers); rates times the step h
        shaped, accel, jerk, gain, max_speed, shaper_linear = row[0], row[1], row[2], row[3], row[4], row[5]
        pos_p, pos_linear, vel_p, i_step, lean, drag = row[6], row[7], row[8], row[9] * h, row[10], row[11]
        alpha = min(1.0, h / row[12]) if row[12] > 0 else 1.0  # the tilt's lag over one step
        jerk_step, capped, climb, descent, land_speed, land_alt = jerk * h, row[13], row[14], row[15], row[16], row[17]
        land_lean, land_trigger, spool, accel_z_step, brake_delay = row[18], row[19], row[20], row[21] * h, row[22]
        drag_linear, vel_d = row[23], row[24]
        d_alpha = min(1.0, h / row[25]) if row[25] > 0 else 1.0  # the D's low-pass over one step
        vd, ad, p_ref, p_own = state[i, _VD], state[i, _AD], state[i, _P_REF], state[i, _P_OWN]
        integral, thrust, v, limit = state[i, _INTEGRAL], state[i, _THRUST], state[i, _V], state[i, _LIMIT]
        last_pos_err, last_v_err, land_v0 = state[i, _LAST_POS], state[i, _LAST_V], state[i, _LAND_V0]
        grounded_s, on_ground_s, land_elapsed = clock[i, _GROUND_S], clock[i, _ON_GROUND_S], clock[i, _LAND_ELAPSED]
        p = complex(position[i, 0], position[i, 1])
        z = position[i, 2]
        stuck = on_ground[i] and law == _DESCEND
        tracked = tracking[i]
        tp, tv = track_p[i], track_v[i]
        alt = target_alt[i]
        request = 0j
        request_n = 0.0
        vz = velocity[i, 2]
        landed = False
        for s in range(steps):
            if queue_len[i] > 0:
                _fall_due(i, now + s * h, setpoint, queue_due, queue_sp, queue_head, queue_len)
            if law == _VELOCITY:
                target = complex(setpoint[i, 0], setpoint[i, 1])
            elif law == _DESCEND and land_elapsed < brake_delay:  # LAND brakes late
                target = land_v0
                land_elapsed += h
            else:
                target = 0j
            if capped > 0.0 and abs(target) > max_speed:
                target *= max_speed / abs(target)
            # The shaper: a jerk- and acceleration-limited desired velocity.
            if tracked:
                vd, ad = tv, 0j
            elif shaped > 0.0:
                err = target - vd
                err_n = abs(err)
                # ArduPilot's square-root controller on the error's length: linear (gain p) near
                # zero, then the rate from which a constant limit L brings the error to zero,
                # sqrt(2 L (e - e0 / 2)), e0 = L / p^2; here p = jerk / accel, L = jerk.
                if err_n > 1e-12:
                    if err_n > shaper_linear:
                        want = math.sqrt(2.0 * jerk * (err_n - 0.5 * shaper_linear))
                    else:
                        want = gain * err_n
                    want = min(want, accel, err_n / h)
                    change = err * (want / err_n) - ad
                else:
                    change = -ad
                change_n = abs(change)
                if change_n > jerk_step:
                    change *= jerk_step / change_n
                ad += change
                dv = ad * h
                if limit != 0j:  # not along the limit while that would grow the velocity error
                    along = (dv * limit.conjugate()).real
                    if along > 0 and (last_v_err * limit.conjugate()).real > 0:
                        dv -= along * limit
                vd += dv
            else:
                vd, ad = target, 0j
            if tracked:
                p_ref = tp
            else:
                dp = vd * h
                if limit != 0j:  # nor the position reference, while that would grow its error
                    along = (dp * limit.conjugate()).real
                    if along > 0 and (last_pos_err * limit.conjugate()).real > 0:
                        dp -= along * limit
                p_ref += dp
            # The position loop back onto the reference (the same square-root controller, p =
            # pos_p, L = accel), then the PI velocity loop.
            v_target = vd
            if pos_p > 0:
                pos_err = p_ref - p_own
                last_pos_err = pos_err
                pos_n = abs(pos_err)
                if pos_n > 1e-12:
                    if pos_n > pos_linear:
                        v_target += pos_err * (math.sqrt(2.0 * accel * (pos_n - 0.5 * pos_linear)) / pos_n)
                    else:
                        v_target += pos_p * pos_err
            v_err = v_target - v
            last_v_err = v_err
            di = i_step * v_err
            if limit != 0j:
                along = (di * limit.conjugate()).real
                if along > 0:
                    di -= along * limit
            integral += di
            if abs(integral) > INTEGRAL_MAX:
                integral *= INTEGRAL_MAX / abs(integral)
            request = ad + vel_p * v_err + integral
            if vel_d > 0.0:  # PX4's D: on the measured acceleration, low-passed (no kick from a step)
                request -= vel_d * state[i, _D_ACCEL]
            request_n = abs(request)
            if request_n > lean:
                limit = request / request_n
                request *= lean / request_n
                request_n = lean
            else:
                limit = 0j
            # The tilt follows with a lag; the airframe flies against drag.
            thrust += (request - thrust) * alpha
            accel_v = thrust - drag * abs(v) * v
            if drag_linear > 0.0:  # (a branch: a profile without it computes exactly what it did)
                accel_v -= drag_linear * v
            if vel_d > 0.0:  # the velocity's derivative over this step, for the D at the next one.
                # In the state array, not a local: one more value carried through the loop cost
                # every row 30-40 % of its time (register pressure), D or none.
                state[i, _D_ACCEL] += (accel_v - state[i, _D_ACCEL]) * d_alpha
            v += accel_v * h
            if stuck:  # on the surface: it moves with it, whatever its controller asks for
                v = surfaces[k]
                p += v * h
            else:
                p += (v + wind[s]) * h
            p_own += v * h
            if tracked:
                tp += tv * h
            # Vertical: direct (the vertical loops are not what coverage depends on).
            if law == _VELOCITY:
                vz = setpoint[i, 2]
            elif law == _CLIMB:
                vz = max(-climb, min(climb, (alt - z) / h))
            elif law == _HOLD:
                vz = max(-1.0, min(1.0, alt - z))
            elif stuck:
                vz = 0.0
            else:  # LAND: to its descent rate from whatever it was doing, at accel_z
                wanted = -(descent if z > land_alt else land_speed)
                vz = max(vz - accel_z_step, min(vz + accel_z_step, wanted), -z / h)
            z += vz * h
            if z <= 1e-9:
                z = 0.0
                if law == _DESCEND and not stuck:
                    stuck = True
                    touched_down[i] = True
            # The land detector: on the ground, and no large lean asked for, for a while.
            if stuck:
                on_ground_s += h  # its throttle winds down to the lower limit first
                quiet = request_n <= land_lean and on_ground_s >= spool
                grounded_s = grounded_s + h if quiet else 0.0
                if grounded_s >= land_trigger:
                    landed = True
                    break
        state[i, _VD], state[i, _AD], state[i, _P_REF], state[i, _P_OWN] = vd, ad, p_ref, p_own
        state[i, _INTEGRAL], state[i, _THRUST], state[i, _V], state[i, _LIMIT] = integral, thrust, v, limit
        state[i, _LAST_POS], state[i, _LAST_V] = last_pos_err, last_v_err
        clock[i, _GROUND_S], clock[i, _ON_GROUND_S], clock[i, _LAND_ELAPSED] = grounded_s, on_ground_s, land_elapsed
        position[i, 0], position[i, 1], position[i, 2] = p.real, p.imag, z
        track_p[i] = tp
        on_ground[i] = stuck
        velocity[i, 0], velocity[i, 1], velocity[i, 2] = v.real, v.imag, vz
        g = v if stuck else v + wind[-1]
        ground_velocity[i, 0], ground_velocity[i, 1], ground_velocity[i, 2] = g.real, g.imag, vz
        lean_request[i] = abs(request)
        landed_out[i] = landed
    return landed_out
