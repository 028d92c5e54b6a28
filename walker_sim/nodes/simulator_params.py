"""The simulator's ROS parameters: declared, typed, described and checked (sim_config) in one place."""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from walker_sim.errors import ParameterError, StateError
from walker_sim.hybrid import SimulationLimits
from walker_sim.model import WalkerModel
from walker_sim.parameters import SPECS, Feet, WalkerParameters
from walker_sim.ros_contract import QUEUE_DEPTH, controller_name_error, node_name_error, shorten
from walker_sim.sim_config import (
    DYNAMIC_PARAMS,
    MODEL_PARAMS,
    MODES,
    ConfigError,
    SimConfig,
    check_dynamic,
    check_rate,
    check_startup_timeout,
    read_terrain,
    type_error_text,
)
from walker_sim.state import WalkerState


def default_initial_state(
    params: WalkerParameters, law: str, phi: float, mu: float, limit: float
) -> WalkerState:
    """The post-impact state of the gait's limit cycle (raises ConfigError when there is none)."""
    from walker_sim.errors import ControlError
    from walker_sim.laws import make_law
    from walker_sim.limit_cycle import find_limit_cycle

    model = WalkerModel(params)
    try:
        control = make_law(law, model, phi=phi, mu=mu, torque_limit=limit)
    except ControlError as exc:
        raise ConfigError(f"initial_gait: {exc}") from None
    try:
        cycle = find_limit_cycle(model, control.torque_flagged)
    except ArithmeticError as exc:  # IntegrationError: the search's trial steps cannot be integrated
        raise ConfigError(
            f"initial_gait: no limit cycle of {law} (phi={phi:g}, mu={mu:g}) on {params.feet.value} feet "
            f"(the search failed: {exc}); set initial_state explicitly"
        ) from None
    if not cycle.converged or cycle.fixed_point is None:
        raise ConfigError(
            f"initial_gait: no limit cycle of {law} (phi={phi:g}, mu={mu:g}) on {params.feet.value} feet "
            f"({cycle.reason}); set initial_state explicitly"
        )
    return cycle.fixed_point


def declare_and_read(node: Node) -> SimConfig:
    """Declare every simulator parameter on ``node`` and read them (ConfigError on a bad value)."""

    def desc(text: str) -> ParameterDescriptor:
        return ParameterDescriptor(description=text)

    typed: list[tuple[str, Any, str]] = [
        ("feet", "semicircular", "flat | semicircular | virtual_flat"),
    ]
    typed += [
        (n, float(SPECS[n].default), f"{SPECS[n].description} [{SPECS[n].unit}]") for n in MODEL_PARAMS[1:]
    ]
    typed += [
        ("rate", 500.0, "tick rate [Hz]"),
        ("mode", "lockstep", "lockstep | realtime"),
        ("controller", "", "node name of the initially active controller ('' = none)"),
        ("command_timeout", 0.5, "watchdog: zero torque after this long without a command [s, wall]"),
        ("torque_limit", 20.0, "saturation of every applied torque [N m]"),
        ("stale_ticks", 2, "realtime: oldest accepted command stamp, in ticks behind the current one"),
        ("fall_height", SimulationLimits.fall_height, "fall when the hip drops below fall_height * l"),
        ("max_leg_angle", SimulationLimits.max_leg_angle, "fall when |theta1| exceeds this [rad]"),
        ("max_step_time", 3.0, "fall when no heel strike for this long [s, sim]"),
        ("duration", 0.0, "stop at this sim time, report 'finished', flush and exit 0 (0 = never) [s]"),
        ("hold_at_end", False, "at duration: keep the node running (halted) instead of exiting"),
        ("startup_timeout", 30.0, "start anyway after waiting this long for wait_for_nodes [s]"),
        ("queue_depth", QUEUE_DEPTH, "history depth of the reliable state topics"),
        ("stats_period", 1.0, "period of the 'stats' status event [s, wall]"),
        ("initial_gait.law", "uvpdw", "gait whose limit cycle is the default initial_state"),
        ("initial_gait.phi", 0.01, "virtual slope of initial_gait.law [rad]"),
        ("initial_gait.mu", 2.5, "torque ratio of initial_gait.law (ctr)"),
        ("max_push", 50.0, "largest accepted push impulse |P| on the push topic [N s]"),
        ("terrain_sigma", 0.0, "random ground steps ~ N(0, sigma^2) at the heel strikes [m] (0 = none)"),
        ("terrain_seed", 0, "seed of the random terrain"),
        ("terrain_steps", 10000, "number of random ground steps (heel strikes 0..N-1)"),
    ]
    for name, default, text in typed:
        try:
            node.declare_parameter(name, default, desc(text))
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            raise ConfigError(type_error_text(name, default, exc)) from None
    for name, ptype, text in (
        (
            "initial_state",
            Parameter.Type.DOUBLE_ARRAY,
            "[theta1, theta2, dtheta1, dtheta2] (default: limit cycle)",
        ),
        ("controllers", Parameter.Type.STRING_ARRAY, "node names of swappable controllers"),
        ("wait_for_nodes", Parameter.Type.STRING_ARRAY, "nodes to discover before the first tick"),
        (
            "wait_for_recorders",
            Parameter.Type.STRING_ARRAY,
            "nodes that record the controllers' effort_command: tick 0 waits for their subscription",
        ),
        ("terrain", Parameter.Type.DOUBLE_ARRAY, "ground step h at heel strike i [m] (h > 0 down)"),
    ):
        try:
            node.declare_parameter(name, ptype, desc(text))
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            raise ConfigError(type_error_text(name, [], exc)) from None

    def get(name: str) -> Any:
        return node.get_parameter(name).value

    def get_list(name: str) -> list[Any]:
        try:
            return list(node.get_parameter(name).value)
        except ParameterUninitializedException:
            return []

    try:
        feet = Feet.parse(str(get("feet")))
        params = WalkerParameters(feet=feet, **{n: get(n) for n in MODEL_PARAMS[1:]})
    except ParameterError as exc:
        raise ConfigError(str(exc)) from None
    rate = get("rate")
    check_rate(rate)
    mode = get("mode")
    if mode not in MODES:
        raise ConfigError(f"mode={mode!r} is invalid: expected one of {', '.join(MODES)}")
    for name in DYNAMIC_PARAMS:
        check_dynamic(name, get(name))
    check_startup_timeout(get("startup_timeout"))
    depth = get("queue_depth")
    if not 1 <= depth <= 100_000:
        raise ConfigError(f"queue_depth={depth!r} is invalid: expected an integer in [1, 100000]")
    gait = {"law": get("initial_gait.law"), "phi": get("initial_gait.phi"), "mu": get("initial_gait.mu")}
    raw_state = get_list("initial_state")
    if raw_state:
        try:
            initial = WalkerState.from_sequence(raw_state, "initial_state")
        except StateError as exc:
            raise ConfigError(str(exc)) from None
        source = "parameter"
    else:
        initial = default_initial_state(params, gait["law"], gait["phi"], gait["mu"], get("torque_limit"))
        source = f"limit cycle of {gait['law']} (phi={gait['phi']:g}, mu={gait['mu']:g})"
    names = [str(get("controller")).strip(), *(str(s).strip() for s in get_list("controllers"))]
    for n in names:
        why = controller_name_error(n, node.get_namespace()) if n else None
        if why is not None:
            raise ConfigError(
                f"controller name {shorten(n)!r} is invalid ({why}): expected a ROS node name "
                "(ASCII letters, digits and '_', not starting with a digit)"
            )
    waits = {name: node_names(name, get_list(name)) for name in ("wait_for_nodes", "wait_for_recorders")}
    terrain = read_terrain(
        get_list("terrain"), get("terrain_sigma"), get("terrain_seed"), get("terrain_steps"), params.l
    )
    return SimConfig(
        params=params,
        rate=rate,
        mode=mode,
        initial_state=initial,
        initial_state_source=source,
        controller=names[0],
        controllers=[n for n in names[1:] if n],
        command_timeout=get("command_timeout"),
        torque_limit=get("torque_limit"),
        stale_ticks=get("stale_ticks"),
        fall_height=get("fall_height"),
        max_leg_angle=get("max_leg_angle"),
        max_step_time=get("max_step_time"),
        duration=get("duration"),
        wait_for_nodes=waits["wait_for_nodes"],
        wait_for_recorders=waits["wait_for_recorders"],
        startup_timeout=get("startup_timeout"),
        queue_depth=depth,
        stats_period=get("stats_period"),
        hold_at_end=get("hold_at_end"),
        gait=gait,
        max_push=get("max_push"),
        terrain=terrain,
    )


def node_names(parameter: str, values: list[Any]) -> list[str]:
    """A list of node names to wait for (blank entries dropped), or ConfigError naming the bad one:
    a name no node can have would be waited for until startup_timeout."""
    names = []
    for i, value in enumerate(values):
        name = str(value).strip()
        if not name:
            continue
        why = node_name_error(name)
        if why is not None:
            raise ConfigError(
                f"{parameter}[{i}]={shorten(name)!r} is invalid ({why}): expected a node name "
                "(recorder, /walker/recorder)"
            )
        names.append(name)
    return names


HELP = f"""usage: simulator [-h] [--ros-args -p NAME:=VALUE ... --params-file FILE -r __ns:=/walker]

The compass_walker simulator node (see docs/topics.md for topics and QoS).

parameters (all declared and typed):
  model     : feet (flat|semicircular|virtual_flat), {", ".join(MODEL_PARAMS[1:])}
  ticking   : rate [Hz]=500.0, mode (lockstep|realtime)=lockstep, duration [s sim]=0.0 (no limit; at it
              the node flushes and exits 0 unless hold_at_end:=true)
  initial   : initial_state [theta1, theta2, dtheta1, dtheta2] (default: limit cycle of
              initial_gait.law=uvpdw with initial_gait.phi=0.01, initial_gait.mu=2.5)
  control   : controller (active node name), controllers (swappable names), torque_limit=20.0,
              command_timeout [s]=0.5, stale_ticks=2
  falls     : fall_height [l]=0.5, max_leg_angle [rad]=1.2, max_step_time [s]=3.0
  startup   : wait_for_nodes (names), wait_for_recorders (names: recorders of the commands),
              startup_timeout [s]=30.0, queue_depth=1000, stats_period [s]=1.0
  disturb   : max_push [N s]=50.0 (push topic), terrain [m per heel strike] or terrain_sigma [m]=0.0,
              terrain_seed=0, terrain_steps=10000 (ground_step topic: the next heel strike)
runtime-settable: {", ".join(DYNAMIC_PARAMS)}
exit codes: 0 stopped normally, 2 invalid parameters or arguments
"""
