"""The simulated actuator: plant, specimen, sensors and interlocks, one loop step at a time.

:class:`ActuatorSimulator` holds the command ``u_k`` for one interval through the plant of
:mod:`rths_msgs_py.models.plants` and measures displacement, velocity and the specimen's
restoring force ``f = k x + c v + m a`` (the paper's 580 kg / 1403 kN/m spring-mass test bed by
default), with optional seeded sensor noise on displacement and force. Which measurement step
``k`` returns is the sampling convention (:mod:`rths_msgs_py.sampling`): ``tick``, the one
taken when command ``k`` is sent (at rest for step 0), or ``end_of_hold``, the one at the end
of its hold. The plant's arithmetic is the same in both; ``tick`` returns each measurement one
step later.

Interlocks (the paper's actuator: stroke +-0.254 m, capacity 489 kN; and a velocity limit): a
command or a state beyond a limit, or not finite, trips the actuator. From then on it holds its
last safe position and reports the :class:`Trip` (step and reason) instead of advancing.

A specimen can change during a test (:mod:`rths_msgs_py.models.specimen`): a stiffness schedule
and a Bouc-Wen hysteretic specimen. With the Table 3 plants (displacement out) only the
specimen's force changes; with a physical plant (``physical``: the specimen is in its states)
the dynamics change with it: each scheduled factor's plant is discretised exactly (ZOH) before
the run and swapped in at its step, and a Bouc-Wen specimen keeps its linear part
``alpha k`` in the states and feeds its hysteretic part ``(1 - alpha) k x_y z`` back as a second
input, held over each of ``substeps`` sub-steps of the loop step.

``ActuatorSimulator.run(commands, whole_record=True)`` simulates a whole command history at
once where nothing in the loop changes within it (a linear plant, a fixed linear specimen): the
plant's exact discrete state-space solution over the record, with the same delay line,
converters, noise draws, derivatives and specimen force as :meth:`ActuatorSimulator.step`, and
the same numbers to round-off. The interlock is screened over the record; the first step that
may trip it and those after are stepped, so a trip is the one :meth:`ActuatorSimulator.step`
reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from rths_actuator_sim.limits import COMMAND_VELOCITY_WINDOW_S, ActuatorLimits, CommandLimits, Trip
from rths_actuator_sim.physical_plants import HystereticPlant, PhysicalPlant
from rths_actuator_sim.plant_response import PlantResponse
from rths_actuator_sim.sensors import Converters, Measurement, MeasurementSeries, SensorNoise
from rths_msgs_py.arrays import FloatArray, all_finite
from rths_msgs_py.models.plants import DiscretePlant, PlantError
from rths_msgs_py.models.specimen import (
    BoucWen,
    Specimen,
    SpecimenError,
    factor_changes,
)
from rths_msgs_py.sampling import DEFAULT_SAMPLING, Sampling, check_sampling

__all__ = ['ActuatorSimulator']


_NEVER = 2**62
"""The step of a change that never comes."""

_Signal = TypeVar('_Signal', FloatArray, float)
"""A signal's value: one step's (a float) or a record's (an array)."""


def _backward_difference(value: _Signal, previous: _Signal, dt: float) -> _Signal:
    """``(value - previous) / dt``: the velocity (acceleration) of a plant without them."""
    return (value - previous) / dt


@dataclass
class _State:
    x: FloatArray
    delay_line: list[float]
    last: Measurement
    held: Measurement  # tick: the measurement taken at the end of the last hold, not yet returned
    plant: DiscretePlant  # the plant of the current stiffness
    stepping: _Stepping  # that plant's update as one product
    hysteretic: HystereticPlant | None = None  # a Bouc-Wen specimen on a physical plant
    stiffness: float = 0.0  # the current linear stiffness: factor k (alpha factor k: Bouc-Wen)
    hysteretic_stiffness: float = 0.0  # (1 - alpha) factor k x_y: f_h = this z
    z: float = 0.0  # the Bouc-Wen variable
    next_change: int = _NEVER  # the step of the next stiffness change
    change: int = 0  # index of the next change in the simulator's list
    prev_displacement: float = 0.0
    prev_velocity: float = 0.0
    step: int = 0
    trip: Trip | None = None
    rng: np.random.Generator = field(default_factory=np.random.default_rng)
    commands: list[float] = field(default_factory=list)  # the last applied (command limits)


@dataclass(frozen=True)
class _Stepping:
    """A plant's step ``[x_next; y] = [A; C] x + [B; D] v`` as one product, and its outputs."""

    update: FloatArray
    drive: FloatArray
    order: int
    exact_derivatives: bool
    measures_force: bool

    @classmethod
    def of(cls, plant: DiscretePlant) -> _Stepping:
        return cls(
            update=np.vstack([plant.a, plant.c]),
            drive=np.concatenate([plant.b, plant.d]),
            order=plant.order,
            exact_derivatives=plant.exact_derivatives,
            measures_force=plant.measures_force,
        )


class ActuatorSimulator:
    """The actuator-specimen plant advanced one loop step at a time.

    Args:
        plant: The plant at the loop rate.
        specimen: The specimen whose restoring force is measured.
        limits: Interlock limits.
        command_limits: The controller's limits on the command (none by default).
        noise: Sensor noise.
        converters: D/A and A/D converters (``None``: ideal).
        sampling: Which measurement :meth:`step` returns (``tick`` or ``end_of_hold``).
        physical: The continuous model behind a physical ``plant`` (its specimen in the states):
            needed for a specimen that changes the plant's dynamics (a schedule, Bouc-Wen). Its
            stiffness is the nominal ``k`` of the schedule and the hysteresis (a trial's drawn
            ``ke``), not ``specimen.stiffness_n_per_m``.

    Raises:
        PlantError: A bad sampling, or a changing specimen on a physical plant without its
            model.

    """

    def __init__(
        self,
        *,
        plant: DiscretePlant,
        specimen: Specimen,
        limits: ActuatorLimits | None = None,
        command_limits: CommandLimits | None = None,
        noise: SensorNoise | None = None,
        converters: Converters | None = None,
        sampling: Sampling = DEFAULT_SAMPLING,
        physical: PhysicalPlant | None = None,
    ) -> None:
        try:
            self.sampling: Sampling = check_sampling(sampling)
        except ValueError as err:
            raise PlantError(str(err)) from None
        self.plant = plant
        self.specimen = specimen
        self.limits = limits or ActuatorLimits()
        self.command_limits = command_limits or CommandLimits()
        self._limit_commands = self.command_limits.limited  # once, not at every step
        self._window = max(1, round(COMMAND_VELOCITY_WINDOW_S * plant.rate_hz))
        self.noise = noise or SensorNoise()
        self.converters = converters
        self.physical = physical
        self._dt = 1.0 / plant.rate_hz
        self._changes = factor_changes(specimen.schedule, rate_hz=plant.rate_hz)
        self._build_plants()
        self.reset()

    def _build_plants(self) -> None:
        """Every plant the specimen will need, one per distinct stiffness factor, before a run."""
        bw, physical = self.specimen.bouc_wen, self.physical
        changing = bool(self._changes) or bw is not None
        if self.plant.measures_force and changing and physical is None:
            msg = (
                'specimen: a changing specimen on a physical plant needs its model '
                '(ActuatorSimulator(physical=...)) to change the dynamics with it'
            )
            raise SpecimenError(msg)
        self._plants: dict[float, DiscretePlant] = {1.0: self.plant}
        self._steppings: dict[int, _Stepping] = {}  # by the plant's id: built once per plant
        self._hysteretic: dict[float, HystereticPlant] = {}
        if physical is None:
            return
        k0 = physical.stiffness_n_per_m
        rate = self.plant.rate_hz
        factors = sorted({1.0, *(f for _, f in self._changes)})
        if bw is not None:
            for factor in factors:
                self._hysteretic[factor] = physical.with_stiffness(
                    bw.alpha * factor * k0
                ).discretise_hysteretic(rate_hz=rate, substeps=bw.substeps)
            return
        factors.remove(1.0)  # the nominal plant is the one given
        plants = physical.discretise_stiffnesses([f * k0 for f in factors], rate_hz=rate)
        self._plants.update(zip(factors, plants, strict=True))

    def _stepping(self, plant: DiscretePlant) -> _Stepping:
        """``plant``'s update as one product, built once per plant of the run."""
        stepping = self._steppings.get(id(plant))
        if stepping is None:
            stepping = self._steppings[id(plant)] = _Stepping.of(plant)
        return stepping

    def _nominal_stiffness(self) -> float:
        """``k``: the physical model's (a trial's drawn ``ke``) or the specimen's."""
        if self.physical is not None:
            return self.physical.stiffness_n_per_m
        return self.specimen.stiffness_n_per_m

    def _set_factor(self, factor: float) -> None:
        """Make ``factor`` the stiffness factor from this step on (plants built beforehand)."""
        s, bw = self._s, self.specimen.bouc_wen
        k = factor * self._nominal_stiffness()
        s.plant = self._plants.get(factor, self.plant)
        s.stepping = self._stepping(s.plant)
        if bw is None:
            s.stiffness = k
            return
        s.stiffness = bw.alpha * k
        s.hysteretic_stiffness = (1.0 - bw.alpha) * k * bw.yield_displacement_m
        s.hysteretic = self._hysteretic.get(factor)

    def _next_change(self) -> None:
        """Apply the change due at this step and arm the next one."""
        s = self._s
        _, factor = self._changes[s.change]
        self._set_factor(factor)
        s.change += 1
        s.next_change = self._changes[s.change][0] if s.change < len(self._changes) else _NEVER

    @property
    def stiffness_factor(self) -> float:
        """The specimen's current stiffness factor (1 = nominal)."""
        s = self._s
        return self._changes[s.change - 1][1] if s.change else 1.0

    @property
    def state(self) -> FloatArray:
        """A copy of the plant's state (the start of the next step)."""
        return self._s.x.copy()

    @property
    def hysteretic_variable(self) -> float:
        """The Bouc-Wen variable ``z`` (0 for a linear specimen)."""
        return self._s.z

    def reset(self) -> None:
        """Return to rest (zero state, no trip, noise generator re-seeded)."""
        self._s = _State(
            x=np.zeros(self.plant.order),
            delay_line=[0.0] * self.plant.delay_steps,
            last=Measurement(displacement=0.0, velocity=0.0, force=0.0),
            held=Measurement(displacement=0.0, velocity=0.0, force=0.0),
            plant=self.plant,
            stepping=self._stepping(self.plant),
            rng=np.random.default_rng(self.noise.seed),
        )
        self._set_factor(1.0)
        if self._changes:
            self._s.next_change = self._changes[0][0]

    @property
    def measured_plant(self) -> DiscretePlant:
        """The plant from command ``k`` to the displacement this simulator returns for step k."""
        return self.plant.as_sampled(self.sampling)

    @property
    def last(self) -> Measurement:
        """The last measurement (the position held after a trip)."""
        return self._s.last

    @property
    def trip(self) -> Trip | None:
        """The trip, once the interlock has tripped."""
        return self._s.trip

    def _trip(self, reason: str) -> None:
        s = self._s
        s.trip = Trip(step=s.step, reason=reason)
        held = s.last.displacement  # hold the last safe position
        force = s.stiffness * held + s.hysteretic_stiffness * s.z
        s.last = Measurement(displacement=held, velocity=0.0, force=force)

    def _command_fault(self, command: float) -> str:
        """Why ``command`` is beyond the command limits ('' when it is not)."""
        limits, recent = self.command_limits, self._s.commands
        if abs(command) > limits.displacement_m:
            return (
                f'command {command:.4g} m beyond the command limit +-{limits.displacement_m:.4g} m'
            )
        jump = command - (recent[-1] if recent else 0.0)
        if abs(jump) > limits.step_m:
            return (
                f'command jumped {jump:.4g} m in one step, beyond the command limit '
                f'{limits.step_m:.4g} m'
            )
        ago = recent[-self._window] if len(recent) >= self._window else 0.0  # from rest
        velocity = (command - ago) / (self._window * self._dt)
        if abs(velocity) > limits.velocity_m_s:
            return (
                f'command moved at {velocity:.4g} m/s over {self._window} steps, beyond the '
                f'command limit +-{limits.velocity_m_s:.4g} m/s'
            )
        return ''

    def _command_history(self, cmds: FloatArray) -> FloatArray:
        """The last :attr:`_window` applied commands (rest before the first), then ``cmds``."""
        recent = np.asarray(self._s.commands, dtype=float)
        return np.r_[np.zeros(self._window - recent.size), recent, cmds]

    def _within_command_limits(self, cmds: FloatArray) -> npt.NDArray[np.bool_]:
        """Per command, whether :meth:`_command_fault` lets it through (all before it applied)."""
        limits, w = self.command_limits, self._window
        full = self._command_history(cmds)
        with np.errstate(invalid='ignore'):
            return (
                (np.abs(cmds) <= limits.displacement_m)
                & (np.abs(cmds - full[w - 1 : -1]) <= limits.step_m)
                & (np.abs((cmds - full[: cmds.size]) / (w * self._dt)) <= limits.velocity_m_s)
            )

    def _fault(self, disp: float, vel: float, force: float, x_next: FloatArray) -> str:
        """Why this step trips the interlock ('' when it does not)."""
        stroke, capacity = self.limits.stroke_m, self.limits.force_n
        finite = math.isfinite(disp) and math.isfinite(vel) and math.isfinite(force)
        if not (finite and all_finite(x_next)):
            return 'the plant state is not finite'
        if abs(disp) > stroke:
            return f'displacement {disp:.4g} m beyond the stroke +-{stroke:g} m'
        if abs(vel) > self.limits.velocity_m_s:
            return f'velocity {vel:.4g} m/s beyond the limit +-{self.limits.velocity_m_s:g} m/s'
        if abs(force) > capacity:
            return f'force {force:.4g} N beyond the capacity {capacity:g} N'
        return ''

    def hold(self, reason: str) -> Trip:
        """Trip from outside (a watchdog): hold the last safe position from now on."""
        if self._s.trip is None:
            self._trip(reason)
        return self._s.trip  # type: ignore[return-value]

    def step(self, command: float) -> Measurement | Trip:
        """Hold ``command`` (m) over one interval and measure at its end.

        The interlock watches the state at the end of the hold in both conventions.

        Returns:
            This step's measurement (``tick``: the one taken when the command arrived, 0 at rest
            for the first; ``end_of_hold``: the one just taken), or the :class:`Trip` when the
            interlock trips now or has tripped.

        """
        s = self._s
        if s.trip is not None:
            return s.trip
        if not math.isfinite(command) or abs(command) > self.limits.stroke_m:
            self._trip(f'command {command!r} m beyond the stroke +-{self.limits.stroke_m:g} m')
            return s.trip  # type: ignore[return-value]
        if self._limit_commands:
            reason = self._command_fault(command)
            if reason:
                self._trip(reason)
                return s.trip  # type: ignore[return-value]
            s.commands.append(command)
            del s.commands[: -self._window]
        if s.step == s.next_change:  # the specimen's stiffness changes from this step on
            self._next_change()
        if self.converters is not None:  # the D/A
            command = self.converters.convert(command)  # type: ignore[assignment]
        if s.delay_line:
            s.delay_line.append(command)
            v = s.delay_line.pop(0)
        else:
            v = command
        z = s.z
        if s.hysteretic is not None:
            disp, vel, acc, force, x_next, z = self._hysteretic_step(v)
        else:
            stepping = s.stepping
            # The state-space update by hand (not python-control): once per loop step.
            both = stepping.update @ s.x + stepping.drive * v
            n = stepping.order
            x_next = both[:n]
            disp = float(both[n])
            if stepping.exact_derivatives:
                vel, acc = float(both[n + 1]), float(both[n + 2])
            else:  # backward differences
                vel = float(_backward_difference(disp, s.prev_displacement, self._dt))
                acc = float(_backward_difference(vel, s.prev_velocity, self._dt))
            if stepping.measures_force:  # the actuator's force, from the plant's own state
                force = float(both[n + 3])
            else:
                bw = self.specimen.bouc_wen
                spring = s.stiffness * disp
                if bw is not None:  # z over the step's displacement increment
                    z = bw.advance(z, (disp - s.prev_displacement) / bw.yield_displacement_m)
                    spring += s.hysteretic_stiffness * z
                force = float(self._force(spring, vel, acc))
        reason = self._fault(disp, vel, force, x_next)
        if reason:
            self._trip(reason)
            return s.trip  # type: ignore[return-value]
        s.x, s.z = x_next, z
        s.prev_displacement, s.prev_velocity = disp, vel
        s.step += 1
        s.last = Measurement(displacement=disp, velocity=vel, force=force)
        taken = self._sensed(disp, vel, force)
        if self.sampling == 'end_of_hold':
            return taken
        out, s.held = s.held, taken
        return out

    def _hysteretic_step(self, v: float) -> tuple[float, float, float, float, FloatArray, float]:
        """One loop step of a physical plant with a Bouc-Wen specimen, in sub-steps.

        Each sub-step holds the command and the hysteretic force ``f_h = (1 - alpha) k x_y z``
        of its start (exact ZOH of the linear part), then advances ``z`` over the sub-step's
        displacement increment (one RK4 step in displacement). The outputs are read at the
        step's end with ``f_h`` of the end.

        Returns:
            ``(displacement, velocity, acceleration, force, state, z)`` at the step's end.

        """
        s = self._s
        hp: HystereticPlant = s.hysteretic  # type: ignore[assignment]
        bw: BoucWen = self.specimen.bouc_wen  # type: ignore[assignment]
        i, x_y, kh = hp.displacement_state, bw.yield_displacement_m, s.hysteretic_stiffness
        x, z = s.x, s.z
        u_v = hp.g_u * v
        xd = float(x[i])
        for _ in range(hp.substeps):
            x = hp.phi @ x + u_v + hp.g_f * (kh * z)
            xd_next = float(x[i])
            z = bw.advance(z, (xd_next - xd) / x_y, steps=1)  # one RK4 step per sub-step
            xd = xd_next
        y = hp.c @ x + hp.d_f * (kh * z)
        return float(y[0]), float(y[1]), float(y[2]), float(y[3]), x, z

    def _force(self, spring: _Signal, vel: _Signal, acc: _Signal) -> _Signal:
        """The specimen's restoring force from its spring force, velocity and acceleration."""
        spec = self.specimen
        return spring + spec.damping_n_s_per_m * vel + spec.mass_kg * acc

    def _sensed(self, disp: float, vel: float, force: float) -> Measurement:
        """What the sensors read of the state just reached: noise, then the A/D."""
        s = self._s
        noise, converters = self.noise, self.converters
        if not (noise.displacement_std_m or noise.force_std_n or converters):
            return s.last
        read_disp, read_force = self._read(disp, force, s.rng)
        return Measurement(displacement=float(read_disp), velocity=vel, force=float(read_force))

    def _read(
        self, disp: FloatArray | float, force: FloatArray | float, rng: np.random.Generator
    ) -> tuple[FloatArray | float, FloatArray | float]:
        """The displacement and force the sensors read (one step's, or every step's in order).

        Noise, one pair of draws per step in the steps' order (displacement, force), then the
        A/D on the displacement.
        """
        noise = self.noise
        if noise.displacement_std_m or noise.force_std_n:
            if isinstance(disp, float):  # one step's pair, in Python floats
                e_disp, e_force = rng.standard_normal(2).tolist()
            else:  # a pair per step, in the steps' order: the same draws
                e_disp, e_force = rng.standard_normal((disp.size, 2)).T
            disp = disp + noise.displacement_std_m * e_disp
            force = force + noise.force_std_n * e_force
        if self.converters is not None:  # the A/D
            disp = self.converters.convert(disp)
        return disp, force

    def why_stepped(self, steps: int) -> str:
        """Why :meth:`run` steps the next ``steps`` commands one by one ('' when it need not).

        The whole record is one linear system when the specimen is linear, its stiffness does
        not change within the record and the interlock has not tripped.
        """
        s = self._s
        if s.trip is not None:
            return 'the interlock has tripped'
        if self.specimen.bouc_wen is not None:
            return 'a hysteretic (Bouc-Wen) specimen'
        if s.next_change < s.step + steps:
            return "the specimen's stiffness changes during the test"
        return ''

    def run(self, commands: npt.ArrayLike, *, whole_record: bool = False) -> MeasurementSeries:
        """Apply a command history, up to a trip.

        By default with :meth:`step`, the node's arithmetic bit for bit. With ``whole_record``
        the record is simulated at once where :meth:`why_stepped` allows: the same numbers to
        round-off (the plant's states are summed in another order), much faster.

        Args:
            commands: The commands (m), one per step.
            whole_record: Simulate the record at once where it can be.

        """
        cmds = np.asarray(commands, dtype=float).reshape(-1)
        if whole_record and not self.why_stepped(cmds.size):
            return self._run_whole_record(cmds)
        return self._run_stepped(cmds)

    def _run_stepped(self, cmds: FloatArray) -> MeasurementSeries:
        """Apply the commands with :meth:`step` (the node's arithmetic), up to a trip."""
        out = np.empty((3, cmds.size))
        for k, u in enumerate(cmds):
            m = self.step(float(u))
            if isinstance(m, Trip):
                return MeasurementSeries(
                    displacement=out[0, :k], velocity=out[1, :k], force=out[2, :k], trip=m
                )
            out[:, k] = (m.displacement, m.velocity, m.force)
        return MeasurementSeries(displacement=out[0], velocity=out[1], force=out[2])

    def _run_whole_record(self, cmds: FloatArray) -> MeasurementSeries:
        """:meth:`step` over every command at once (a linear plant, a fixed linear specimen).

        Every step is computed as :meth:`step` computes it, on arrays: the D/A, the delay line,
        the plant's outputs and states (:class:`PlantResponse`), the derivatives, the force,
        the interlock's limits, the sensors (one noise pair per step, in order) and the
        sampling convention. The steps before the first command refused or state that may trip
        are committed; from that step on :meth:`step` runs, and reports the trip.
        """
        s, plant, limits = self._s, self._s.plant, self.limits
        accepted = np.isfinite(cmds) & (np.abs(cmds) <= limits.stroke_m)
        if self._limit_commands:
            accepted &= self._within_command_limits(cmds)
        ok = cmds.size if accepted.all() else int(np.argmin(accepted))
        held = cmds[:ok] if self.converters is None else self.converters.convert(cmds[:ok])
        line = np.concatenate([np.asarray(s.delay_line, dtype=float), held])
        v = line[:ok]
        with np.errstate(over='ignore', invalid='ignore'):
            response = PlantResponse(plant, s.x, v)
            y = response.outputs
            disp = y[:, 0]
            if plant.exact_derivatives:
                vel, acc = y[:, 1], y[:, 2]
            else:
                vel = _backward_difference(disp, np.r_[s.prev_displacement, disp[:-1]], self._dt)
                acc = _backward_difference(vel, np.r_[s.prev_velocity, vel[:-1]], self._dt)
            spring = s.stiffness * disp
            force = y[:, 3] if plant.measures_force else self._force(spring, vel, acc)
            within = (
                np.isfinite(disp)
                & np.isfinite(vel)
                & np.isfinite(force)
                & (np.arange(ok) < response.safe_steps)
                & (np.abs(disp) <= limits.stroke_m)
                & (np.abs(vel) <= limits.velocity_m_s)
                & (np.abs(force) <= limits.force_n)
            )
        done = ok if within.all() else int(np.argmin(within))
        read_disp, read_force = self._read(disp[:done], force[:done], s.rng)
        out = np.stack([read_disp, vel[:done], read_force])
        if done:
            last = Measurement(
                displacement=float(disp[done - 1]),
                velocity=float(vel[done - 1]),
                force=float(force[done - 1]),
            )
            s.x = response.state(done)
            s.delay_line = line[done : done + plant.delay_steps].tolist()
            s.prev_displacement, s.prev_velocity = last.displacement, last.velocity
            if self._limit_commands:
                s.commands = self._command_history(cmds[:done])[done:].tolist()
            s.step += done
            s.last = last
            if self.sampling == 'tick':  # each measurement is returned one step later
                first = (s.held.displacement, s.held.velocity, s.held.force)
                s.held = Measurement(
                    displacement=float(out[0, -1]),
                    velocity=float(out[1, -1]),
                    force=float(out[2, -1]),
                )
                out[:, 1:] = out[:, :-1]
                out[:, 0] = first
        if done == cmds.size:
            return MeasurementSeries(displacement=out[0], velocity=out[1], force=out[2])
        rest = self._run_stepped(cmds[done:])
        return MeasurementSeries(
            displacement=np.r_[out[0], rest.displacement],
            velocity=np.r_[out[1], rest.velocity],
            force=np.r_[out[2], rest.force],
            trip=rest.trip,
        )
