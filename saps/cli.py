"""The ``saps`` command line.

Every command checks its input; bad input prints one clear message naming
the file/option, the value and what is allowed, and exits with status 2
(no traceback).  The checks are those of :mod:`saps.validate` (each limit
written once); library errors name the parameter (``speed_kmh``) and the CLI
names the option that set it (``--speed``): option ``dest``-s are the
parameters' names, so :func:`_option_of` finds the option.  An option given
twice is refused, and so are options that contradict each other.  A
computation that cannot give a trustworthy result (NaN, overflow,
divergence) exits with status 3 and says what and why.  A closed output
pipe (``saps results DIR | head``) ends quietly with status 141, as a
program stopped by SIGPIPE.

``saps run`` builds a :class:`saps.run.Case` from its options and runs it
through :func:`saps.run.simulate_case`, the path of every sweep case: a
new :class:`~saps.run.Case` field with an option of the same ``dest``
reaches the plant without further code here.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import warnings
from pathlib import Path

import numpy as np

from . import __version__, validate
from .errors import ComputationError, SapsError, SapsInputError, SimulationError

EXIT_INPUT = 2
EXIT_SIMULATION = 3
EXIT_PIPE = 141          # 128 + SIGPIPE, what a shell reports for a program killed by it

#: library parameter -> the option dests that may set it (in this order)
_ALIASES = {"dt": ("rate",), "speed": ("speed_kmh",), "design_speed": ("design_speed_kmh",),
            "store": ("dir", "out"), "seed": ("seed", "seeds"), "settle": (),
            "controller_rate": ("rate",)}


# ----------------------------------------------------------------- parsing helpers
class _Once(argparse.Action):
    """Store an option's value; the same option twice is an error (exit 2),
    not "the last one wins"."""

    def __call__(self, parser, namespace, values, option_string=None):
        given = namespace.__dict__.setdefault("_given", set())
        if self.dest in given and option_string:
            parser.error(f"{option_string} given twice; give each option once")
        given.add(self.dest)
        setattr(namespace, self.dest, values)


class _Append(argparse._AppendAction):
    """A repeatable option (``--fault``, ``--perturb``); recorded as given."""

    def __call__(self, parser, namespace, values, option_string=None):
        namespace.__dict__.setdefault("_given", set()).add(self.dest)
        super().__call__(parser, namespace, values, option_string)


def _given(args, dest: str) -> bool:
    """Whether the command line gave the option of ``dest`` (else it holds its default)."""
    return dest in getattr(args, "_given", ())


def _not_applicable(args, dest: str, why: str, allowed: str, value=None, to: str = ""):
    """Refuse option ``dest``: given, but without effect on what the command does
    (an option is never silently ignored).  Exit 2 naming the option and why."""
    raise SapsInputError(f"does not apply{' to ' + to if to else ''}: {why}", key=dest,
                         value=getattr(args, dest, None) if value is None else value,
                         allowed=allowed)


def _option_of(parser: argparse.ArgumentParser | None, key: str | None) -> str | None:
    """The option (or positional's name) of ``parser`` that sets parameter ``key``."""
    if parser is None or not key:
        return None
    dests = (key, *_ALIASES.get(key, ()))
    for dest in dests:
        for action in parser._actions:
            if action.dest == dest and not isinstance(action, argparse._HelpAction):
                if action.option_strings:
                    return max(action.option_strings, key=len)
                return action.metavar or action.dest.upper()
    return None


def _parse_bands(text: str):
    bands = []
    for part in text.split(","):
        try:
            lo, hi = (float(v) for v in part.split("-"))
        except ValueError:
            raise SapsInputError("bad frequency band", key="bands", value=part,
                                 allowed="comma-separated LO-HI pairs in Hz, e.g. 1-8,8-16") from None
        if not (0 <= lo < hi) or not np.isfinite(hi):
            raise SapsInputError("band must have 0 <= LO < HI, finite", key="bands", value=part,
                                 allowed="e.g. 1-8,8-16")
        bands.append((lo, hi))
    return tuple(validate.no_duplicates("bands", bands))


def _parse_seeds(text, key="seed"):
    seeds = validate.value_list(key, text)
    if any(s != round(s) or s < 0 for s in seeds):
        raise SapsInputError("seeds must be non-negative integers", key=key,
                             value=text, allowed="e.g. 1,2,3 or 1:5:1")
    return validate.no_duplicates(key, [int(x) for x in seeds])


def _parse_names(key, text):
    """A comma list of names, each once."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise SapsInputError("no name given", key=key, value=text, allowed="a comma list")
    return validate.no_duplicates(key, names)


def _vehicle(args):
    from .params import load_vehicle
    return load_vehicle(args.vehicle)


def _emit_json(obj):
    from .io import to_json
    text = to_json(obj, what="the JSON output")           # NaN/inf: ComputationError, exit 3
    print(text)


def _case(args, **fields):
    """A :class:`saps.run.Case` from the options whose dest is a Case field
    (``--weights`` makes the controller ``custom``), plus ``fields``."""
    from .control import parse_weights
    from .run import Case
    weights = getattr(args, "weights", None)
    controller = getattr(args, "controller", None)
    if weights is not None and controller is not None:
        raise SapsInputError("--weights replaces the controller's weights: give --controller "
                             "or --weights, not both", key="weights", value=weights,
                             allowed=f"--weights alone (without --controller {controller})")
    opts = {name: getattr(args, name) for name in Case.field_names()
            if getattr(args, name, None) is not None}
    if isinstance(opts.get("perturb"), list):          # --perturb KEY=FACTOR, repeated
        from .uncertainty import parse_perturb
        opts["perturb"] = parse_perturb(",".join(opts["perturb"]))
    if weights is not None:
        opts["weights"], opts["controller"] = parse_weights(weights), "custom"
    if getattr(args, "rate", None) is not None:
        opts["dt"] = 1.0 / validate.rate("rate", args.rate)
    opts.update(fields)
    return Case(**opts)


def _controller_kind(case) -> str | None:
    """The controller kind of a resolved case (:data:`saps.controllers.KINDS`),
    ``None`` for the passive vehicle; as :func:`saps.run.design_controller`
    reads it, without designing."""
    if case.passive:
        return None
    from .controllers import resolve
    if case.controller == "custom":                      # --weights
        from .schedule import TABLE_SEP
        return "scheduled" if any(TABLE_SEP in k for k, _ in case.weights) else "lqg"
    return resolve(case.controller).kind


#: the case options that act only on a controlled vehicle
_CONTROLLER_OPTIONS = ("design_model", "design_speed_kmh", "sensor_sigma", "estimator",
                       "dampers", "lag", "lag_time", "sensor_noise", "mr_command", "faults",
                       "fallback", "d_min")
#: the case options whose effect depends on the case (checked by _inactive), in the
#: order they are reported
_CASE_RULES = (*_CONTROLLER_OPTIONS, "suspension", "seed")
_PASSIVE = ("it acts on the controller and its dampers, and the passive vehicle has neither "
            "(it runs the vehicle file's passive primary dampers)")
_LAG_FREE = {"active": "the ideal actuator applies the reference force without the Eq. 3 lag",
             "mr": "the MR dampers have their own dynamics (the vehicle file's [mr_damper]), "
                   "not the lag of Eq. 3"}


def _inactive(dest: str, case, kind: str | None) -> tuple[str, str] | None:
    """Why option ``dest`` has no effect on the checked, resolved ``case`` of
    controller ``kind``, and where it would: ``(why, allowed)``; ``None`` when
    it acts.  The one list of what acts where (``saps run``, ``saps design``,
    ``saps sweep``)."""
    if dest in _CONTROLLER_OPTIONS and kind is None:
        return _PASSIVE, "with a controller"
    if dest == "design_speed_kmh" and kind in ("skyhook", "scheduled"):
        return ((f"a {kind} controller has no design speed: "
                 + ("it designs its LQG and Kalman filter at every speed of its grid"
                    if kind == "scheduled" else "it has no Kalman filter and no track model")),
                "an lqg or hinf controller")
    if dest == "sensor_sigma" and kind == "skyhook":
        return ("a skyhook controller has no Kalman filter (it integrates the bogie "
                "accelerations)", "an lqg, scheduled or hinf controller")
    if dest == "estimator" and kind not in ("lqg", "scheduled"):
        return (f"it chooses the state of the LQR state feedback, and a {kind} controller "
                "has none", "an lqg or scheduled controller")
    if dest in ("lag", "lag_time") and case.dampers != "semi-active":
        return _LAG_FREE[case.dampers], "with --dampers semi-active"
    if dest == "mr_command" and case.dampers != "mr":
        return "the command law is the MR dampers'", "with --dampers mr"
    if dest == "fallback" and not case.faults:
        return "a fallback acts only on a detected fault", "with --fault SPEC"
    if dest == "d_min" and case.dampers != "semi-active":
        return ("it sets the off-state of the ideal semi-active dampers",
                "with --dampers semi-active")
    if dest == "suspension" and case.model != "detailed":
        return (f"it chooses the element path of the nonlinear detailed model; the "
                f"{case.model} plant has only one", "with --model detailed")
    if dest == "seed" and not _random_track(case.track) and not (kind and case.sensor_noise):
        return (f"the track {case.track!r} is not random and there is no sensor noise: "
                "every seed gives the same run", "a random track (a spectrum, a slab term, "
                "vehicle) or --sensor-noise > 0 with a controller")
    return None


def _random_track(spec: str) -> bool:
    """Whether a track spec draws random numbers (the seed matters)."""
    from .track import parse_track_spec
    return parse_track_spec(spec).kind not in ("harmonic", "csv")


def _refuse_inactive(args, cases, what: str = "", controller="--controller NAME (or --weights)"):
    """Refuse every case option given on the command line that acts on none of
    ``cases`` (checked, resolved), naming it and why (:func:`_inactive`);
    ``what`` names several cases (``"any case of this sweep"``), ``controller``
    the option that gives a controller."""
    kinds: dict = {}
    for dest in _CASE_RULES:
        if not _given(args, dest):
            continue
        why = None
        for c in cases:
            if c.controller not in kinds:
                kinds[c.controller] = _controller_kind(c)
            why = _inactive(dest, c, kinds[c.controller])
            if why is None:
                break
        if why is not None:
            reason, allowed = why
            if reason == _PASSIVE:
                allowed = f"with {controller}"
            _not_applicable(args, dest, reason, allowed, to=what)


# ----------------------------------------------------------------- commands
def _mode_figures(args, modes, drawing_of):
    """--plot DIR: a picture per mode in 0-20 Hz; --animate N: a GIF of mode N."""
    from .plots import animate_mode, save_mode_pictures
    if args.animate is not None and not args.plot:
        raise SapsInputError("--animate needs --plot DIR (the folder for the GIF)",
                             key="animate", value=args.animate)
    folder = validate.output_folder("plot", args.plot)
    shown = [m for m in modes if m.frequency_hz <= 20.0]
    if args.animate is not None and not (1 <= args.animate <= len(modes)):
        raise SapsInputError("no such mode", key="animate", value=args.animate,
                             allowed=f"1..{len(modes)} (the mode numbers of the listing)")
    files = save_mode_pictures([drawing_of(m) for m in shown], folder, prefix=args.model)
    if args.animate is not None:
        files.append(animate_mode(drawing_of(modes[args.animate - 1]),
                                  folder / f"{args.model}_mode{args.animate:02d}.gif"))
    print(f"wrote {len(files)} file(s) to {folder}", file=sys.stderr)


def cmd_modes(args):
    from .modal import reduced_modes
    from .reduced import build_reduced
    p = _vehicle(args)
    validate.positive("fmax", args.fmax, "Hz")
    if args.model != "detailed":
        for dest, why in (("speed_kmh", "has no creep forces: its modes do not depend on the "
                                        "speed"), ("fmax", "lists all its 7 modes")):
            if _given(args, dest):
                _not_applicable(args, dest, f"the {args.model} model {why} (the option is for "
                                "the detailed model)", "with --model detailed")
    if args.plot:
        validate.output_folder("plot", args.plot)
    if args.model == "detailed":
        from .detailed.linear import detailed_modes
        from .detailed.vehicle import build_detailed
        speed = validate.speed_kmh("speed_kmh", args.speed_kmh)
        model = build_detailed(p, speed=speed / 3.6)
        modes = detailed_modes(model, damped=not args.undamped, fmax=args.fmax)
        modes = [m for m in modes if m.damping_ratio < 1.0]          # oscillatory modes
        drawing_of = None
        if args.plot or args.animate is not None:
            from .plots import detailed_mode_drawing
            drawing_of = lambda m: detailed_mode_drawing(model, m)  # noqa: E731
    else:
        model = build_reduced(p, args.model)
        modes = reduced_modes(model, damped=not args.undamped)
        from .plots import reduced_mode_drawing
        drawing_of = lambda m: reduced_mode_drawing(model, m)  # noqa: E731
    out = validate.finite_result({"model": args.model, "damped": not args.undamped,
                                  "vehicle": p.source, "modes": [m.to_json() for m in modes]},
                                 f"the modes of the {args.model} model")
    if args.plot or args.animate is not None:
        _mode_figures(args, modes, drawing_of)
    if args.json:
        _emit_json(out)
        return 0
    groups = list(modes[0].participation) if modes else []
    if args.model == "detailed":
        groups = [g for g in groups if not g.endswith("_internal")]
    short = {"carbody_bounce": "cb bounce", "carbody_pitch": "cb pitch",
             "carbody_bending": "cb bending", "bogie_bounce": "bg bounce", "bogie_pitch": "bg pitch",
             "carbody_rigid": "cb rigid", "bogie_longitudinal": "bg long.", "bogie_lateral": "bg lat.",
             "wheelset": "wheelset", "converter": "converter"}
    head = (f"{'#':>3} {'f [Hz]':>8} {'zeta':>6}  " + " ".join(f"{short.get(g, g)[:10]:>10}" for g in groups)
            + "  label")
    print(f"{args.model} model, {p.source}" + (" (undamped)" if args.undamped else ""))
    print("participation = share of modal kinetic energy (cb = car-body, bg = bogies)")
    print(head)
    for k, m in enumerate(modes, start=1):
        parts = " ".join(f"{100 * m.participation[g]:9.0f}%" for g in groups)
        print(f"{k:3d} {m.frequency_hz:8.2f} {m.damping_ratio:6.3f}  {parts}  {m.label}")
    return 0


def cmd_run(args):
    from .run import run_summary, simulate_case
    from .run import evaluate as evaluate_run
    p = _vehicle(args)
    _run_speed(args)
    case = _case(args).resolved().check()
    _refuse_inactive(args, [case])
    out = None
    if args.out:
        out = validate.output_folder("out", args.out)
        for name in ("timeseries.csv", "run.json"):
            validate.output_file("out", out / name)
    result, design = simulate_case(case, p)
    summary = run_summary(result, evaluate_run(result), p)
    if design is not None:
        summary["design_model"] = case.design_model
    if case.speed_profile is not None:          # comfort along the ramp, 5 s windows
        from .schedule import ramp_windows
        summary["ramp_windows"] = ramp_windows(result)
    validate.finite_result(summary, "the run's summary")
    if out is not None:
        _write_run(out, result, summary)
    if args.json:
        _emit_json(summary)
        return 0
    settings = result.settings
    ctrl = summary["controller"] + (f" (designed on {case.design_model}, {case.dampers})"
                                     if design is not None else "")
    print(f"saps run: {settings.model} model, {ctrl}, "
          + (f"speed profile {case.speed_profile} (km/h, km/h, s)" if case.speed_profile
             else f"{summary['speed_kmh']:.1f} km/h")
          + f", {settings.duration:g} s, track {settings.track}, "
          f"seed {settings.seed}")
    bands = list(summary["band_rms"]["front"])
    print(f"{'position':>8} {'N_MVz':>7} " + " ".join(f"{'RMS ' + b + ' Hz':>12}" for b in bands))
    for pos in summary["nmvz"]:
        row = " ".join(f"{summary['band_rms'][pos][b]:12.4f}" for b in bands)
        print(f"{pos:>8} {summary['nmvz'][pos]:7.3f} {row}")
    if "dampers" in summary:
        d = summary["dampers"]
        print(f"dampers: peak force {d['max_force_overall_n'] / 1e3:.2f} kN, at d_min "
              f"{100 * d['share_at_d_min']:.0f}% / at d_max {100 * d['share_at_d_max']:.0f}% of the "
              f"time, RMS reference {np.mean(d['rms_reference_n']) / 1e3:.2f} kN, "
              f"applied {np.mean(d['rms_applied_n']) / 1e3:.2f} kN per wheelset, "
              f"energy-equivalent damping {d['equivalent_damping_n_s_per_m'] / 1e3:.1f} kN s/m "
              "per damper")
    if "ramp_windows" in summary:
        w = summary["ramp_windows"]
        print("comfort along the ramp, 6 a_w,rms per 5 s window (saps.schedule.ramp_windows):")
        print(f"{'t [s]':>7} {'km/h':>7} " + " ".join(f"{pos:>7}" for pos in summary["nmvz"]))
        for k, t in enumerate(w["t_start_s"]):
            print(f"{t:7.0f} {w['speed_kmh'][k]:7.1f} "
                  + " ".join(f"{w[pos][k]:7.3f}" for pos in summary["nmvz"]))
    print(f"(band RMS in m/s^2; wall time {summary['wall_time_s']:.2f} s)")
    if args.out:
        print(f"time histories and settings written to {args.out}")
    return 0


def _run_speed(args):
    """``--speed``, or the first speed of ``--speed-profile`` (the run starts
    there): the run has one speed at its start, given once."""
    profile = args.speed_profile
    if profile is None:
        if args.speed_kmh is None:
            raise SapsInputError("the run needs a speed", key="speed_kmh",
                                 allowed="--speed KMH, or a ramp --speed-profile V0:V1:T[:T0]")
        return
    from .speed_profile import parse_speed_profile
    parse_speed_profile(profile, key="speed_profile")        # a bad profile: its own error
    v0 = float(profile.split(":")[0])
    if args.speed_kmh is None:
        args.speed_kmh = v0
    elif not np.isclose(args.speed_kmh, v0, rtol=1e-12, atol=0.0):
        _not_applicable(args, "speed_kmh", f"the run follows --speed-profile {profile}, which "
                        f"starts at {v0:g} km/h", f"--speed {v0:g} (the ramp's start), or no "
                        "--speed")


def cmd_design(args):
    from .run import design_controller
    p = _vehicle(args)
    case = _case(args).resolved()
    if case.passive:
        raise SapsInputError("the passive vehicle has no controller to design",
                             key="controller", value="passive",
                             allowed="a preset (cz, ctheta, q, tz, ttheta, Q1, Q2, ...) or --weights")
    case = case.check()
    _refuse_inactive(args, [case])
    design = design_controller(case, p)
    out = validate.finite_result(design.summary(), "the design summary")
    if args.json:
        _emit_json(out)
        return 0
    if out.get("kind", "lqg") != "lqg":            # scheduled, skyhook, hinf: their summary
        print(f"{out['kind']} controller {out['controller']} on the {out['design_model']} model")
        for key, value in out.items():
            if key not in ("controller", "kind", "design_model"):
                print(f"  {key}: {value}")
        return 0
    g = out["gain_norms"]
    print(f"LQG {out['controller']} on the {out['design_model']} model, weights {out['weights']}, "
          f"R = {out['R']:g}, Kalman noise at {out['design_speed_kmh']:.0f} km/h")
    print(f"|K_lqr|_2 = {g['K_lqr']:.4g}, |K_kalman|_2 = {g['K_kalman']:.4g}")
    for title, key in (("closed-loop poles (plant + observer)", "poles_closed_loop"),
                       ("observer poles", "poles_observer")):
        print(title + ":")
        for z in out[key]:
            print(f"  {z['re']:11.3f} {z['im']:+11.3f}j   f = {z['frequency_hz']:7.3f} Hz, "
                  f"zeta = {z['damping_ratio']:.3f}")
    return 0


def cmd_tune(args):
    from .tune import Tuner, TuneSettings
    p = _vehicle(args)
    seeds = tuple(_parse_seeds(args.seeds, key="seeds"))
    validate.duration("duration", args.duration)
    if args.name is not None:                 # never a built-in's name (it would shadow it)
        from .controllers import check_preset_name
        check_preset_name(args.name, args.controller, key="name")
        if not args.write:
            _not_applicable(args, "name", "it names the preset that --write stores; without "
                            "--write nothing is stored", "with --write")
    if args.controller != "lqg" and _given(args, "preset"):
        _not_applicable(args, "preset", f"it chooses the LQG weights tuned (Q1 or Q2); "
                        f"--controller {args.controller} tunes the {args.controller} "
                        "controller's own parameters", "with --controller lqg (the default)")
    speed = validate.speed_kmh("speed", args.speed) / 3.6
    if args.controller == "lqg":
        tuner = Tuner(p, TuneSettings(preset=args.preset, model=args.model, seeds=seeds,
                                      duration=args.duration, design_model=args.design_model,
                                      speed=speed))
    else:                                   # (the tuner checks the plant name)
        from .tune import tune_controller_kind
        if args.design_model is not None:
            raise SapsInputError("a skyhook or hinf preset keeps its own design model",
                                 key="design_model", value=args.design_model,
                                 allowed="only with --controller lqg")
        kind_settings = TuneSettings(preset="Q1", model=args.model, seeds=seeds,
                                     duration=args.duration, speed=speed)
    if args.write:
        from .control import TUNED_FILE
        validate.output_file("write", TUNED_FILE)
    if args.controller == "lqg":
        result = tuner.run()
        result["check_other_speeds"] = tuner.check_speeds(result["weights"])
    else:
        result = tune_controller_kind(args.controller, p, kind_settings)
        result["check_other_speeds"] = []
    if args.write:
        _store_tuned(result, args)
    if args.json:
        _emit_json(result)
        return 0
    def f(x, fmt, scale=1.0):                 # None: an infeasible design (see its note)
        return "-" if x is None else format(x / scale, fmt)
    for st in result["steps"]:
        w = ", ".join(f"{k}={v:.3g}" for k, v in st["weights"].items()) or "passive"
        print(f"{st['step']:>26}  {w:48s} cost {f(st['cost'], '.3f')}  front "
              f"{f(st['ratio_front'], '.3f')} centre {f(st['ratio_centre'], '.3f')}  peak "
              f"{f(st['peak_force_n'], '.2f', 1e3)} kN" + (f"  ({st['note']})" if st["note"] else ""))
    r = result["result"]
    print(f"{_tuned_name(args)}: {result['weights']}: N_MVz front {100 * (r['ratio_front'] - 1):+.0f}%, "
          f"centre {100 * (r['ratio_centre'] - 1):+.0f}%, peak force {r['peak_force_n'] / 1e3:.2f} kN")
    for c in result["check_other_speeds"]:
        print(f"  at {c['speed_kmh']:g} km/h: front {100 * (c['ratio_front'] - 1):+.0f}%, "
              f"centre {100 * (c['ratio_centre'] - 1):+.0f}%, peak {c['peak_force_n'] / 1e3:.2f} kN")
    return 0


def _tuned_name(args) -> str:
    """The preset name ``saps tune --write`` stores: ``--name``, else
    ``PRESET-tuned`` (LQG) or ``KIND-tuned-MODEL``."""
    custom = getattr(args, "name", None)
    if custom:
        return custom
    kind = getattr(args, "controller", "lqg")
    return f"{args.preset}-tuned" if kind == "lqg" else f"{kind}-tuned-{args.model}"


def _store_tuned(result, args):
    """Write the tuned preset into models/controllers.toml (atomically)."""
    from .control import store_preset
    r = result["result"]
    custom = getattr(args, "name", None)
    name = _tuned_name(args)
    kind = getattr(args, "controller", "lqg")
    speed = getattr(args, "speed", 230.0)
    store_preset(name, {
        "kind": result.get("kind", "lqg"),
        "parameters": result["weights"],
        "command": "saps tune "
                   + (f"--preset {args.preset} " if kind == "lqg" else f"--controller {kind} ")
                   + f"--model {args.model} "
                   + (f"--design-model {dm} " if (dm := getattr(args, "design_model", None)) else "")
                   + f"--seeds {args.seeds} --duration {args.duration:g} "
                   + (f"--speed {speed:g} " if speed != 230.0 else "")
                   + (f"--name {name} " if custom else "") + "--write",
        "tuned_on": result.get("settings", {}).get("model", args.model),
        "ratio_front": r["ratio_front"], "ratio_centre": r["ratio_centre"],
        "peak_force_n": r["peak_force_n"], "saps_version": __version__})


def _write_run(out: Path, result, summary):
    from .io import atomic_write_csv, atomic_write_json
    cols = {"time_s": result.t, **result.channels}
    atomic_write_csv(out / "timeseries.csv", cols)
    header = {**summary, "saps_version": __version__,
              "columns": {"time_s": "s", **{k: _unit(k) for k in result.channels}}}
    atomic_write_json(out / "run.json", header)


#: a 7-DOF state (saps.reduced: Zc, dZc, thc, dthc, Zt1, ..., dtht2, q, dq)
_STATE = re.compile(r"d?(Z[ct]\d*|th[ct]\d*|q)")


def _state_unit(state: str) -> str:
    """m, m/s, rad or rad/s of a 7-DOF state (q: the bending coordinate, in m)."""
    base = "rad" if state.lstrip("d").startswith("th") else "m"
    return base + "/s" if state.startswith("d") else base


def _unit(name: str) -> str:
    """The unit of a result channel (:func:`saps.run.channel`) in ``run.json``."""
    if name == "speed":
        return "m/s"
    if name.startswith(("a_", "sensor_")):
        return "m/s^2"
    if name.startswith(("est_", "true_")):           # a state of the design model
        state = name.split("_", 1)[1]
        if not _STATE.fullmatch(state):
            return "1"                               # numbered (no design model)
        return _state_unit(state)
    if _STATE.fullmatch(name):                       # a state of the reduced plant
        return _state_unit(name)
    if name.endswith("_velocity"):
        return "m/s"
    if name.endswith(("_force", "_demand")) or name.startswith(("u_ref", "u_applied",
                                                                "contact_")):
        return "N"
    return "m"                                       # rail levels Zw, damper strokes


def cmd_calibrate(args):
    from .detailed.calibration import calibrate_beam, write_calibrated_vehicle
    p = _vehicle(args)
    validate.duration("duration", args.duration)
    validate.integer("seed", args.seed, lo=0)
    if args.fe_damping is not None:
        validate.in_range("fe_damping", args.fe_damping, 0.0, 1.0, lo_open=True, hi_open=True)
    if args.write:
        validate.output_file("write", args.write)
        if Path(args.write).resolve() == Path(p.source).resolve():
            raise SapsInputError("refusing to overwrite the input vehicle file", key="write",
                                 value=args.write, allowed="a new file name")
    if args.plot:
        validate.output_folder("plot", args.plot)
        validate.output_file("plot", Path(args.plot) / "calibration_fig7.png")
    beam_f = None
    if args.beam_frequency == "vehicle":
        beam_f = p.carbody.bending_frequency
    elif args.beam_frequency is not None:
        try:
            beam_f = float(args.beam_frequency)
        except ValueError:
            beam_f = float("nan")
        if not (np.isfinite(beam_f) and beam_f > 0):
            raise SapsInputError("bad beam frequency", key="beam_frequency",
                                 value=args.beam_frequency,
                                 allowed="a frequency > 0 Hz, or 'vehicle'")
    r = calibrate_beam(p, fe_damping=args.fe_damping, duration=args.duration, seed=args.seed,
                       beam_frequency=beam_f)
    out = validate.finite_result({**r.to_json(), "vehicle": p.source, "written_to": args.write},
                                 "the beam calibration")
    edge = [k for k, at in r.at_limit.items() if at]
    if edge:
        raise ComputationError(
            f"the beam calibration did not converge: {' and '.join(edge)} ended at the end of "
            f"the search grid (xi_1 {r.xi1:.4g}, H_cb {r.hcb:.3f} m, beam at "
            f"{r.settings['beam_frequency_hz']:.2f} Hz, the FE's first vertical bending at "
            f"{r.settings['fe_bending_frequency_hz'] or float('nan'):.2f} Hz); nothing written")
    if args.write:
        write_calibrated_vehicle(Path(p.source), Path(args.write), r)
    if args.plot:
        import io as _io

        from .io import atomic_write_bytes
        from .plots import plot_calibration
        fig = plot_calibration(r)
        buf = _io.BytesIO()
        fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
        atomic_write_bytes(Path(args.plot) / "calibration_fig7.png", buf.getvalue())
    if args.json:
        _emit_json(out)
        return 0
    fe_f = r.settings["fe_bending_frequency_hz"]
    print(f"beam calibration against the FE car-body (rigid motion constrained, converter rigid, "
          f"FE modal damping {r.settings['fe_damping']:g}, {args.duration:g} s):")
    print(f"  beam at {r.settings['beam_frequency_hz']:.2f} Hz ("
          + ("the FE's first vertical bending" if beam_f is None and fe_f is not None
             else f"the FE's first vertical bending: {fe_f:.2f} Hz" if fe_f is not None
             else "the FE modes are not classified") + ")")
    print(f"  xi_1 = {r.xi1:.4f}   (vehicle file {p.carbody.bending_damping_ratio:g})")
    print(f"  H_cb = {r.hcb:.3f} m (vehicle file {p.carbody.neutral_axis_height:g} m)")
    print(f"  {'channel':>12} {'NRMSE':>7} {'RMS ratio':>10} {'PSD log err':>12}")
    for k, f in r.fit.items():
        print(f"  {k:>12} {f['nrmse']:7.3f} {f['rms_ratio']:10.3f} {f['psd_log_error']:12.3f}")
    if args.write:
        print(f"calibrated vehicle written to {args.write}")
    return 0


def cmd_sweep(args):
    import shlex
    from .sweep import expand_cases, format_summary, run_sweep
    validate.output_folder("out", args.out)
    models = _parse_names("model", args.model)
    speeds = validate.value_list("speed_kmh", args.speed_kmh)
    seeds = _parse_seeds(args.seed)
    controllers = _parse_names("controller", args.controller)
    design_models = _parse_names("design_model", args.design_model)
    if args.jobs is not None:
        validate.integer("jobs", args.jobs, lo=1)
    _jobs_or_scheduler(args)
    crossed = ("model", "speed_kmh", "seed", "controller", "design_model", "payload", "lag_time")
    # the controller options (faults, fallback, off-state, MR law) are read with a
    # controller of the sweep: a passive case has none and drops them (an option that
    # acts on no case of the sweep is refused below)
    active = [c for c in controllers if c != "passive"]
    if not active and args.fault_cases is not None:
        _not_applicable(args, "fault_cases", _PASSIVE,
                        "with --controllers NAME,... (not only passive)")
    base = _case(argparse.Namespace(**{k: v for k, v in vars(args).items()
                                       if k not in crossed}),
                 **({"controller": active[0]} if active else {}))
    options = {k: v for k, v in base.to_dict().items()
               if k not in (*crossed, "weights", "duration", "track")}
    knobs = [(F, T) for F in _knob_values("payload", args.payload)
             for T in _knob_values("lag_time", args.lag_time)]
    cases = []
    for faults in _fault_cases(args.fault_cases, base.faults):
        for F, T in knobs:
            cases += expand_cases(models, validate.no_duplicates("speed_kmh", speeds),
                                  controllers, design_models=design_models, seeds=seeds,
                                  duration=base.duration, track=base.track,
                                  **{**options, "faults": faults, "payload": F, "lag_time": T})
    validate.case_count("cases", len(cases))
    cases = list(dict.fromkeys(cases))
    _refuse_inactive(args, cases, "any case of this sweep",
                     controller="--controllers NAME,... (not only passive)")
    s = run_sweep(cases, args.out, vehicle=args.vehicle, jobs=args.jobs,
                  scheduler=args.scheduler, progress=not args.no_progress,
                  retry_failed=args.retry_failed,
                  description={"command": shlex.join(["saps", *sys.argv[1:]])})
    if args.json:
        _emit_json(s.to_json())
    else:
        print(format_summary(s))
    return 130 if s.interrupted else (EXIT_SIMULATION if s.failed else 0)


def _jobs_or_scheduler(args):
    """``--jobs`` counts local worker processes: with ``--scheduler`` there are none."""
    if args.scheduler is not None and _given(args, "jobs"):
        _not_applicable(args, "jobs", "with --scheduler the Dask cluster's workers run the "
                        "cases, no local worker process", "--jobs N without --scheduler")


def _knob_values(name, text):
    """The values of a sweep's knob (``[None]``: not given, the vehicle file's)."""
    if text is None:
        return [None]
    return validate.no_duplicates(name, validate.value_list(name, text))


def _fault_cases(text, common):
    """The fault sets of a sweep: ``common`` (the ``--fault`` ones) alone, or
    one set per entry of ``--fault-cases`` (``none``: ``common`` alone) with
    ``common`` added."""
    from .faults import parse_faults
    parse_faults(common)                           # errors name --fault
    if text is None:
        return [tuple(common)]
    sets = []
    for entry in _parse_names("fault_cases", text):
        extra = () if entry == "none" else (entry,)
        try:
            parse_faults([*common, *extra])
        except SapsInputError as exc:              # a bad entry, or one on a --fault target
            exc.key = "fault_cases"
            raise
        sets.append(tuple(common) + extra)
    return sets


def cmd_results(args):
    from .store import CASES, MANIFEST, ResultStore, format_report
    store = ResultStore(args.dir, create=False)
    if not ((store.path / MANIFEST).exists() or (store.path / CASES).is_dir()):
        hint = (f"; {store.path / 'store'} is one (a `saps paper` folder holds its store there)"
                if (store.path / "store" / MANIFEST).exists() else "")
        raise SapsInputError("not a result store: it has neither a manifest nor case files" + hint,
                             key="dir", value=str(store.path),
                             allowed="a folder written by `saps sweep --out DIR` (or DIR/store "
                                     "of `saps paper --out DIR`)")
    checked = _store_vehicle(store, args) if args.vehicle is not None else None
    if args.repair:
        r = store.repair_manifest()
        print(f"rebuilt {store.path / 'manifest.json'} from the case files: {r['listed']} cases "
              f"({r['from_case_files']} from case files, {r['kept_from_manifest']} still to run "
              f"from the old manifest; old manifest {r['old_manifest']}"
              + (", kept as manifest.json.corrupt" if r["old_manifest"] == "unreadable" else "")
              + ")", file=sys.stderr)
        for c in r["corrupt_case_files"]:
            print(f"  corrupt, not listed: {c['id']}: {c['reason']}", file=sys.stderr)
        if r["old_manifest"] != "ok":
            print("  cases that were never started are not in the case files: rerun the "
                  "sweep command to list and run them", file=sys.stderr)
    rep = store.report()
    if checked is not None:
        rep["vehicle_check"] = checked
    if args.json:
        _emit_json(rep)
    else:
        print(format_report(rep))
        if checked is not None:
            print(f"the results are of {checked['vehicle']} (digest {checked['digest']})")
    return 0


def _store_vehicle(store, args) -> dict:
    """``saps results DIR --vehicle FILE``: the store's results must be of FILE
    (its digest: the manifest's, else every readable case file's); refused
    before anything is read further or repaired."""
    from .run import vehicle_digest
    from .store import CorruptCase, StoreError
    p = _vehicle(args)
    digest = vehicle_digest(p)
    try:
        manifest = store.manifest()
    except StoreError:                                 # unreadable: the case files tell
        manifest = None
    if manifest is not None:
        found = {manifest.get("vehicle_digest"): manifest.get("vehicle")}
    else:
        found = {}
        for cid in store.case_ids():
            try:
                rec = store.read_case(cid, check_arrays=False)
            except (FileNotFoundError, CorruptCase):   # not listed by a repair either
                continue
            found.setdefault(rec.get("vehicle_digest"), rec.get("vehicle"))
    found.pop(None, None)                            # a case failed before its vehicle loaded
    if set(found) != {digest}:
        held = ", ".join(f"{v} (digest {d})" for d, v in found.items()) or "no vehicle recorded"
        raise SapsInputError(f"the store's results are not of this vehicle file: they are of "
                             f"{held}", key="vehicle", value=f"{p.source} (digest {digest})",
                             allowed="the vehicle file the store was computed with, or no "
                                     "--vehicle")
    return {"vehicle": p.source, "digest": digest}


def cmd_paper(args):
    import time
    from .paper import build_report, run_paper
    seeds = _parse_seeds(args.seeds, key="seeds")
    validate.duration("duration", args.duration)
    _jobs_or_scheduler(args)
    out = validate.output_folder("out", args.out)
    for name in ("report.html", "report.pdf", "paper.json"):
        validate.output_file("out", out / name)
    _vehicle(args)
    t0 = time.perf_counter()
    r = run_paper(out, plant=args.plant, duration=args.duration, seeds=seeds, jobs=args.jobs,
                  scheduler=args.scheduler, vehicle=args.vehicle, progress=not args.no_progress)
    rep = build_report(out, out / "report.html", vehicle=args.vehicle)
    _report_gaps(rep)
    s = r["sweep"]
    _report_worker_deaths("saps paper", s)
    print(f"saps paper: {r['n_cases']} cases ({s.skipped} already done, {s.ok} run, {s.failed} failed) "
          f"on the {args.plant} plant; report {rep.html} (and .pdf); wall time "
          f"{time.perf_counter() - t0:.0f} s")
    return 130 if s.interrupted else (EXIT_SIMULATION if s.failed else 0)


def cmd_study(args):
    import time
    from .robustness import build_study_report, load_config, run_study, study_gaps
    t0 = time.perf_counter()
    cfg = load_config(args.config)
    if cfg.get("kind") != args.name:
        raise SapsInputError("the study config is not of this study", source=cfg["_source"],
                             key="kind", value=cfg.get("kind"), allowed=args.name)
    if args.jobs is not None:
        validate.integer("jobs", args.jobs, lo=1)
    _jobs_or_scheduler(args)
    out = validate.output_folder("out", args.out)
    for name in ("report.html", "report.pdf", "robustness.json", "stability.json"):
        validate.output_file("out", out / name)
    _vehicle(args)
    r = run_study(out, cfg, vehicle=args.vehicle, jobs=args.jobs, scheduler=args.scheduler,
                  progress=not args.no_progress)
    t_report = time.perf_counter()
    html = build_study_report(out, out / "report.html", vehicle=args.vehicle)
    t_report = time.perf_counter() - t_report
    s, gaps, meta = r["sweep"], study_gaps(out, vehicle=args.vehicle), r["meta"]
    _report_worker_deaths(f"saps study {args.name}", s)
    # the study's wall time (robustness.json, the report's) counts the cases and the
    # stability checks of each invocation; this invocation also built the report
    print(f"saps study {args.name}: {r['n_cases']} cases ({s.skipped} already done, {s.ok} run, "
          f"{s.failed} failed, of which {gaps['diverged']} diverged runs in all: unstable "
          f"closed loops, reported as such); report {html} (and .pdf); wall time "
          f"{time.perf_counter() - t0:.0f} s: cases and stability checks {r['wall_time_s']:.0f} s "
          f"(over all {len(meta['invocations'])} invocation(s) of the study: "
          f"{meta['wall_time_s']:.0f} s), report {t_report:.0f} s")
    return 130 if s.interrupted else (EXIT_SIMULATION if gaps["failed"] or gaps["missing"]
                                      else 0)


def _report_worker_deaths(name, summary):
    """Each worker process of the sweep that died, on stderr (``saps sweep``
    has them in its summary)."""
    from .sweep import format_worker_deaths
    for line in format_worker_deaths(summary):
        print(f"{name}: warning: {line}", file=sys.stderr)


def _report_gaps(rep):
    """A partial report says so on stderr too, with every case it lacks."""
    if not rep.partial:
        return
    print(f"saps: the report {rep.html} is PARTIAL: " + rep.gaps_text(), file=sys.stderr)
    for kind, rows in (("missing", rep.missing), ("failed", rep.failed),
                       ("corrupt", rep.corrupt)):
        for r in rows:
            print(f"  {kind}: {r}", file=sys.stderr)


def cmd_report(args):
    from .paper import build_report
    validate.input_folder("dir", args.dir, "the --out folder of `saps paper`")
    out = validate.output_file("out", args.out)
    validate.output_file("out", out.with_suffix(".pdf"))
    rep = build_report(Path(args.dir), out, vehicle=args.vehicle)
    _report_gaps(rep)
    print(f"wrote {rep.html} and {rep.pdf}" + (" (partial)" if rep.partial else ""))
    return 0


def cmd_track(args):
    from . import track
    p = _vehicle(args)
    validate.choice("spectrum", args.spectrum, track.SPECTRA)
    band = None
    if args.band:
        parts = args.band.split(":")
        try:
            if len(parts) != 2:
                raise ValueError
            band = (float(parts[0]), float(parts[1]))
        except ValueError:
            raise SapsInputError("bad wavelength band", key="band", value=args.band,
                                 allowed="LMIN:LMAX in m, e.g. 1:120") from None
        for v in band:
            validate.positive("band", v, "m")
        if band[0] >= band[1]:
            raise SapsInputError("LMIN must be smaller than LMAX", key="band", value=args.band,
                                 allowed="LMIN:LMAX with 0 < LMIN < LMAX, e.g. 1:120")
    slab = None
    if args.slab_amplitude is not None:
        slab = validate.harmonic_amplitude("slab_amplitude", args.slab_amplitude,
                                           allow_zero=True) or None
    if args.vehicle is not None and not slab:
        _not_applicable(args, "vehicle", "the profile takes only the slab length "
                        "(track.slab_length) from the vehicle file, and it has no slab term",
                        "with --slab-amplitude M > 0")
    length, dx = validate.track_grid(args.length, args.dx)
    validate.integer("seed", args.seed, lo=0)
    out = validate.output_file("out", args.out)
    kind = "spectrum+slab" if slab else "spectrum"
    text = args.spectrum + (f"@{args.band}" if band else "") + (f"+slab={slab:g}" if slab else "")
    spec = track.TrackSpec(text, kind, spectrum=args.spectrum, band=band, slab_a1=slab)
    profile = track.build_profile(spec, length=length, dx=dx, seed=args.seed, track=p.track)
    profile.to_csv(out)
    rms = validate.finite_result(float(np.sqrt(np.mean((profile.z - profile.z.mean()) ** 2))),
                                 "the profile's RMS")
    print(f"wrote {args.out}: {len(profile.x)} points, {profile.x[-1]:g} m, "
          f"RMS {rms * 1e3:.3f} mm ({profile.source})")
    return 0


def cmd_comfort(args):
    from . import comfort
    if args.vehicle is not None:
        _not_applicable(args, "vehicle", "the comfort of measured or simulated accelerations "
                        "(EN 12299 weighting, Sperling) does not depend on the vehicle",
                        "no --vehicle (the CSV is all the input)")
    bands = _parse_bands(args.bands)
    report = comfort.comfort_of_csv(args.file, bands=bands)
    if args.json:
        _emit_json(report)
        return 0
    print(f"{args.file}: fs = {report['fs_hz']:g} Hz, duration {report['duration_s']:g} s")
    names = [f"{lo:g}-{hi:g}" for lo, hi in bands]
    print(f"{'column':>16} {'N_MVz':>7} {'RMS':>8} {'Wz':>6} " + " ".join(f"{n + ' Hz':>10}" for n in names))
    for col, r in report["columns"].items():
        b = " ".join(f"{r['band_rms'][n]:10.4f}" for n in names)
        print(f"{col:>16} {r['nmvz']:7.3f} {r['rms']:8.4f} {r['wz']:6.2f} {b}")
    print("(RMS and band RMS in m/s^2; a band LO-HI is LO <= f < HI, an ideal band-pass of "
          "the record's spectrum)")
    return 0


def cmd_scan(args):
    from .reduced import build_reduced, track_response
    p = _vehicle(args)
    speeds = validate.value_list("speed_kmh", args.speed_kmh)
    for v in speeds:
        validate.speed_kmh("speed_kmh", v)
    wavelength = validate.wavelength("wavelength", args.wavelength)
    amplitude = validate.harmonic_amplitude("amplitude", args.amplitude)
    if args.model != "detailed" and _given(args, "at_speed"):
        _not_applicable(args, "at_speed", f"the {args.model} model is linear, with no speed "
                        "to linearise at (the option is for the detailed model)",
                        "with --model detailed")
    note = ""
    if args.model == "detailed":
        # one linearisation at --at-speed (the creep damping f11/V is the only speed
        # dependence of the linearised model)
        from .detailed.linear import harmonic_response
        from .detailed.vehicle import build_detailed
        at = validate.speed_kmh("at_speed", args.at_speed)
        table = harmonic_response(build_detailed(p, speed=at / 3.6), np.asarray(speeds) / 3.6,
                                  wavelength, amplitude)
        note = f", linearised at {at:g} km/h"
    else:
        model = build_reduced(p, args.model)
        table = [track_response(model, v / 3.6, wavelength, amplitude) for v in speeds]
    rows = [{"speed_kmh": float(v), "frequency_hz": float(v / 3.6 / wavelength),
             "front": float(a[0]), "centre": float(a[1]), "rear": float(a[2])}
            for v, a in zip(speeds, table)]
    validate.finite_result(rows, "the harmonic response")
    from .identify import local_maxima
    maxima = {pos: [float(speeds[i]) for i in local_maxima([r[pos] for r in rows])]
              for pos in ("front", "centre")}
    if args.json:
        _emit_json({"model": args.model, "wavelength_m": wavelength,
                    "amplitude_m": amplitude, "response": rows, "local_maxima_kmh": maxima,
                    **({"linearised_at_kmh": at} if args.model == "detailed" else {})})
        return 0
    print(f"{args.model} model{note}, harmonic track lambda = {wavelength:g} m, "
          f"amplitude {amplitude:g} m: floor acceleration amplitude [m/s^2]")
    print(f"{'km/h':>7} {'f [Hz]':>7} {'front':>9} {'centre':>9} {'rear':>9}")
    for r in rows:
        print(f"{r['speed_kmh']:7.1f} {r['frequency_hz']:7.2f} {r['front']:9.4f} "
              f"{r['centre']:9.4f} {r['rear']:9.4f}")
    peak = max(rows, key=lambda r: r["centre"])
    print(f"centre peak at {peak['speed_kmh']:g} km/h ({peak['frequency_hz']:.2f} Hz)")
    for pos in ("front", "centre"):
        print(f"{pos} local maxima at " + (", ".join(f"{v:g}" for v in maxima[pos]) or "none")
              + " km/h")
    return 0


def cmd_identify(args):
    from .identify import (check_output_path, format_result, identify, load_targets,
                           write_identified_vehicle)
    p = _vehicle(args)
    if args.out:
        check_output_path(p.source, args.out)
    r = identify(p, load_targets(args.targets), [k.strip() for k in args.free.split(",")
                                                 if k.strip()])
    failures = r.failures           # not converged, residual > fit.tolerance, not identifiable
    written = args.out if args.out and not failures else None
    if written:
        import shlex
        write_identified_vehicle(p.source, written, r, shlex.join(["saps", *sys.argv[1:]]))
    if args.json:
        _emit_json({**r.to_json(), "written_to": written})
    else:
        print(format_result(r) + (f"\nwrote {written}" if written else ""))
    if failures:
        raise SapsError("; ".join(failures) + "; no vehicle file written")
    return 0


# ----------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    """The parser; each option's ``dest`` is the name of the parameter it sets
    (a :class:`saps.run.Case` field where there is one)."""
    from .run import SUSPENSIONS
    from .track import DEFAULT_TRACK
    ap = argparse.ArgumentParser(prog="saps", description=(
        "Semi-active primary suspensions for high-speed railway vehicles: "
        "reduced and detailed (Exudyn) models, LQG control, ride comfort."))
    ap.add_argument("--version", action="version", version=f"saps {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name, help_, func, vehicle="vehicle file (TOML); default models/hs_trailer.toml"):
        sp = sub.add_parser(name, help=help_, description=help_)
        sp.register("action", None, _Once)           # an option twice is an error
        sp.register("action", "store", _Once)
        sp.register("action", "append", _Append)
        sp.add_argument("--vehicle", metavar="FILE", default=None, help=vehicle)
        sp.set_defaults(func=func, _parser=sp)
        return sp

    sp = add("modes", "modal analysis: frequencies, damping ratios, participation", cmd_modes)
    sp.add_argument("--model", choices=("classic", "coupling", "detailed"), default="coupling")
    sp.add_argument("--speed", dest="speed_kmh", type=float, default=230.0, metavar="KMH",
                    help="detailed model only: speed for the creep forces (default 230)")
    sp.add_argument("--fmax", type=float, default=20.0, metavar="HZ",
                    help="detailed model only: highest frequency listed (default 20)")
    sp.add_argument("--undamped", action="store_true", help="undamped modes (K, M only)")
    sp.add_argument("--json", action="store_true", help="print one JSON object")
    sp.add_argument("--plot", metavar="DIR", help="write a picture of each mode in 0-20 Hz")
    sp.add_argument("--animate", type=int, metavar="N",
                    help="also write a GIF of mode N (numbered as listed, from 1)")

    def add_design(sp):
        sp.add_argument("--design-model", choices=("coupling", "classic"), default="coupling")
        sp.add_argument("--design-speed", dest="design_speed_kmh", type=float, default=230.0,
                        metavar="KMH", help="speed of the Kalman process-noise model of the lqg and "
                             "hinf kinds (default 230)")
        sp.add_argument("--sensor-sigma", type=float, default=0.02, metavar="M/S2",
                        help="accelerometer noise assumed by the Kalman filter (default 0.02; "
                             "not skyhook)")
        sp.add_argument("--rate", type=float, default=1000.0, metavar="HZ",
                        help="controller (and sampling) rate, default 1000 Hz")

    def add_controller(sp):
        sp.add_argument("--controller", default=None, metavar="NAME",
                        help="passive (default), cz, ctheta, q, tz, ttheta, Q1, Q2, Q1-tuned, "
                             "Q2-tuned, NAME-scheduled[-fixed], skyhook, hinf, ... (docs/control.md)")
        sp.add_argument("--weights", metavar="NAME=VALUE,...",
                        help="own LQR weights instead of a preset, e.g. cz=1e7,q=2e5 "
                             "(not with --controller)")
        add_design(sp)

    def add_plant_options(sp):
        from .mr_damper import COMMAND_LAWS
        sp.add_argument("--dampers", choices=("semi-active", "active", "mr"), default="semi-active",
                        help="semi-active (Eq. 2-3), mr (the MR damper of the vehicle file's "
                             "[mr_damper], docs/mr_damper.md) or an ideal actuator (reference only)")
        sp.add_argument("--mr-command", choices=COMMAND_LAWS, default=None,
                        help="MR dampers: command law, inverse (default), inverse-lead (the "
                             "inverse with the driver's lags compensated) or Dyke's "
                             "clipped-optimal")
        sp.add_argument("--fault", dest="faults", action="append", default=None, metavar="SPEC",
                        help="a damper or sensor fault, TARGET=MODE[@ONSET]: damperN=soft|hard, "
                             "SENSOR=lost|bias:VALUE (e.g. sensor_bogie1_front=bias:0.1); "
                             "repeat for several at once")
        sp.add_argument("--fallback", choices=("observer", "passive", "none"), default=None,
                        help="on a detected fault: observer (default; re-designed Kalman filter "
                             "without a faulty sensor, passive for a stuck damper), passive, none")
        sp.add_argument("--d-min", dest="d_min", type=float, default=None, metavar="N_S_PER_M",
                        help="off-state of the ideal semi-active dampers (default: the vehicle "
                             "file's d_min)")
        sp.add_argument("--lag", choices=("force", "coefficient"), default="force",
                        help="Eq. 3 lag on the force (paper) or on the damping coefficient")
        sp.add_argument("--sensor-noise", type=float, default=0.0, metavar="M/S2",
                        help="white noise added to the accelerometers in the run")
        sp.add_argument("--suspension", choices=SUSPENSIONS, default=None,
                        help="detailed model: fast (default; the linear elements as one "
                             "generalised force, symbolic contacts) or connectors (the reference "
                             "path: every element its own connector)")

    def add_knobs(sp, lists=False):
        """The uncertainty knobs (saps.uncertainty): the plant's vehicle only."""
        from .uncertainty import LAG_RANGE
        many = " (a comma list or A:B:STEP: one case per value)" if lists else ""
        sp.add_argument("--payload", type=str if lists else float, default=None,
                        metavar="F" + (",F" if lists else ""),
                        help="share of the vehicle file's [payload] on the car-body, 0 = tare "
                             ".. 1 = full" + many + "; the controller stays designed on the "
                             "nominal vehicle")
        sp.add_argument("--lag-time", dest="lag_time", type=str if lists else float, default=None,
                        metavar="S" + (",S" if lists else ""),
                        help="the dampers' T_r of Eq. 3, {:g}..{:g} s".format(*LAG_RANGE) + many)
        sp.add_argument("--perturb", action="append", default=None, metavar="KEY=FACTOR",
                        help="scale a real-valued vehicle-file value section.key by FACTOR > 0 "
                             "for the plant (e.g. yaw_damper.damping=1.5); repeat for several")

    sp = add("run", "time simulation of one case on a synthesized track", cmd_run)
    sp.add_argument("--model", choices=("classic", "coupling", "detailed", "detailed-linear"),
                    default="coupling")
    add_controller(sp)
    add_plant_options(sp)
    add_knobs(sp)
    sp.add_argument("--speed-profile", dest="speed_profile", default=None, metavar="V0:V1:T[:T0]",
                    help="a speed ramp from V0 to V1 km/h over T s (after T0 s at V0); "
                         "the run starts at V0 (--speed may be left out)")
    sp.add_argument("--estimator", choices=("kalman", "true"), default="kalman",
                    help="state for the LQR: Kalman estimate, or the true state (diagnostic)")
    sp.add_argument("--speed", dest="speed_kmh", type=float, default=None, metavar="KMH",
                    help="{:g}..{:g} km/h; needed unless --speed-profile".format(
                        *validate.SPEED_KMH))
    sp.add_argument("--duration", type=float, default=60.0, metavar="S",
                    help="{:g}..{:g} s (default 60)".format(*validate.DURATION))
    sp.add_argument("--seed", type=int, default=1, metavar="N",
                    help="of a random track and the sensor noise (default 1)")
    sp.add_argument("--track", default=DEFAULT_TRACK, metavar="SPEC",
                    help=f"track spec (default {DEFAULT_TRACK}); see docs/track.md")
    sp.add_argument("--json", action="store_true")
    sp.add_argument("--out", metavar="DIR", help="write time histories (CSV) and settings (JSON)")

    sp = add("design", "design an LQG controller and print gains and poles", cmd_design)
    add_controller(sp)
    sp.add_argument("--json", action="store_true")

    sp = add("tune", "tune Q1/Q2 weights by the paper's procedure (one at a time, then combine)",
             cmd_tune)
    sp.add_argument("--controller", choices=("lqg", "skyhook", "hinf"), default="lqg",
                    help="what is tuned: the LQG weights of --preset (default), the modal "
                         "skyhook gains c_z, c_theta, or the H-infinity performance gain and "
                         "8-16 Hz peak (each design checked as it would run)")
    sp.add_argument("--preset", choices=("Q1", "Q2"), default="Q2",
                    help="the LQG weights tuned (--controller lqg; default Q2)")
    sp.add_argument("--model", default="coupling",
                    help="tuning plant: coupling, classic, detailed or detailed-linear")
    sp.add_argument("--speed", type=float, default=230.0, metavar="KMH",
                    help="tuning speed (default 230 km/h)")
    sp.add_argument("--design-model", default=None,
                    help="model the LQG is designed on (default: the plant if reduced, "
                         "else coupling)")
    sp.add_argument("--seeds", default="1,2,3", metavar="N,N,...")
    sp.add_argument("--duration", type=float, default=30.0, metavar="S")
    sp.add_argument("--write", action="store_true",
                    help="store the result as PRESET-tuned (or --name) in models/controllers.toml")
    sp.add_argument("--name", default=None, metavar="NAME",
                    help="preset name for --write (default PRESET-tuned); only with --write")
    sp.add_argument("--json", action="store_true")

    sp = add("track", "synthesize a vertical track profile and write it as CSV", cmd_track,
             vehicle="vehicle file whose track.slab_length the slab term takes (with "
                     "--slab-amplitude > 0); default models/hs_trailer.toml")
    sp.add_argument("--spectrum", required=True, metavar="NAME",
                    help="german-low, german-high, chinese-ballastless, fra-1..fra-6")
    sp.add_argument("--slab-amplitude", type=float, default=None, metavar="M",
                    help="first slab harmonic a1 [m] (5.45 m periodicity); 0 for none")
    sp.add_argument("--band", metavar="LMIN:LMAX", help="wavelength band [m]")
    sp.add_argument("--length", type=float, required=True, metavar="M",
                    help=f"<= {validate.TRACK_LENGTH_MAX / 1e3:g} km, at most "
                         f"{validate.TRACK_POINTS_MAX:.0e} grid points")
    sp.add_argument("--dx", type=float, default=0.05, metavar="M")
    sp.add_argument("--seed", type=int, default=1, metavar="N")
    sp.add_argument("--out", required=True, metavar="FILE.csv")

    sp = add("comfort", "ride comfort (EN 12299 N_MVz, Sperling Wz, band RMS) of a CSV", cmd_comfort,
             vehicle="not used: the comfort of a CSV does not depend on the vehicle (refused)")
    sp.add_argument("file", metavar="FILE.csv", help="time column [s] + acceleration columns [m/s^2]")
    sp.add_argument("--bands", default="1-8,8-16", metavar="LO-HI,...",
                    help="frequency bands in Hz (default 1-8,8-16): each LO <= f < HI, an "
                         "ideal band-pass of the record's spectrum")
    sp.add_argument("--json", action="store_true")

    sp = add("sweep", "run many cases (speed x controller x model x seed) into a result store",
             cmd_sweep)
    sp.add_argument("--model", default="coupling", metavar="M[,M]",
                    help="classic, coupling, detailed, detailed-linear (comma list)")
    sp.add_argument("--speeds", dest="speed_kmh", default="150:350:10", metavar="A:B:STEP",
                    help="km/h")
    sp.add_argument("--controllers", dest="controller", default="passive,Q1,Q2",
                    metavar="C,C,...")
    sp.add_argument("--design-model", default="coupling", metavar="D[,D]")
    sp.add_argument("--seeds", dest="seed", default="1", metavar="N,N,...")
    sp.add_argument("--duration", type=float, default=60.0, metavar="S")
    sp.add_argument("--track", default=DEFAULT_TRACK, metavar="SPEC")
    sp.add_argument("--rate", type=float, default=1000.0, metavar="HZ")
    add_plant_options(sp)
    add_knobs(sp, lists=True)
    sp.add_argument("--fault-cases", metavar="F,F,...",
                    help="one case per entry (with the --fault ones): a fault SPEC, or none "
                         "for the healthy controller; a sweep over single faults")
    sp.add_argument("--design-speed", dest="design_speed_kmh", type=float, default=230.0,
                    metavar="KMH")
    sp.add_argument("--sensor-sigma", type=float, default=0.02, metavar="M/S2")
    sp.add_argument("--out", metavar="DIR", required=True, help="the result store folder")
    sp.add_argument("--jobs", type=int, default=None, metavar="N",
                    help="local worker processes (default: all cores; not with --scheduler)")
    sp.add_argument("--scheduler", metavar="ADDRESS", help="a Dask distributed scheduler")
    sp.add_argument("--retry-failed", action="store_true")
    sp.add_argument("--no-progress", action="store_true")
    sp.add_argument("--json", action="store_true")

    sp = add("results", "list what a result store holds and what is missing", cmd_results,
             vehicle="check that the store's results are of this vehicle file (exit 2 if "
                     "not); default: no check")
    sp.add_argument("dir", metavar="DIR")
    sp.add_argument("--repair", action="store_true",
                    help="rebuild DIR/manifest.json from the case files first")
    sp.add_argument("--json", action="store_true")

    sp = add("paper", "run the whole paper study (every figure and table), then the report",
             cmd_paper)
    sp.add_argument("--out", default="results/paper", metavar="DIR")
    sp.add_argument("--plant", choices=("detailed", "detailed-linear", "coupling", "classic"),
                    default="detailed",
                    help="study plant (default detailed, the nonlinear Exudyn model; "
                         "detailed-linear: it linearised at each speed, docs/linear_plant.md)")
    sp.add_argument("--duration", type=float, default=60.0, metavar="S")
    sp.add_argument("--seeds", default="1,2,3", metavar="N,N,...")
    sp.add_argument("--jobs", type=int, default=None, metavar="N")
    sp.add_argument("--scheduler", metavar="ADDRESS")
    sp.add_argument("--no-progress", action="store_true")

    sp = add("study", "run a study beyond the paper into a resumable store, then its report "
                      "(robustness: studies/robustness.toml)", cmd_study)
    sp.add_argument("name", choices=("robustness",), metavar="NAME", help="robustness")
    sp.add_argument("--config", metavar="FILE.toml", default=None,
                    help="the study config (default studies/NAME.toml)")
    sp.add_argument("--out", default="results/robustness", metavar="DIR")
    sp.add_argument("--jobs", type=int, default=None, metavar="N")
    sp.add_argument("--scheduler", metavar="ADDRESS")
    sp.add_argument("--no-progress", action="store_true")

    sp = add("report", "build the HTML report of a paper run", cmd_report)
    sp.add_argument("dir", metavar="DIR", help="the --out folder of saps paper")
    sp.add_argument("--out", required=True, metavar="PATH")

    sp = add("calibrate", "fit xi_1 and H_cb of the beam to the FE car-body (Sec. 3.2.2)",
             cmd_calibrate)
    sp.add_argument("--fe-damping", type=float, default=None, metavar="ZETA",
                    help="modal damping of the FE modes (assumed; default: the detailed "
                         "plant's, carbody.bending_damping_ratio)")
    sp.add_argument("--beam-frequency", default=None, metavar="HZ|vehicle",
                    help="natural frequency of the fitted beam (default: the FE car-body's "
                         "first vertical bending, as in the paper; 'vehicle': the vehicle "
                         "file's carbody.bending_frequency)")
    sp.add_argument("--duration", type=float, default=60.0, metavar="S")
    sp.add_argument("--seed", type=int, default=1, metavar="N")
    sp.add_argument("--write", metavar="FILE", help="write a vehicle file with the fitted values")
    sp.add_argument("--plot", metavar="DIR", help="write the Fig. 7 comparison")
    sp.add_argument("--json", action="store_true")

    sp = add("identify", "fit vehicle-file values to measured modes and resonance speeds "
             "(detailed model, linearised); see docs/identify.md", cmd_identify)
    sp.add_argument("--targets", required=True, metavar="TARGETS.toml")
    sp.add_argument("--free", required=True, metavar="KEY,KEY,...",
                    help="vehicle-file values to fit, e.g. bogie.pitch_inertia "
                         "(bounds in TARGETS)")
    sp.add_argument("--out", metavar="NEW.toml",
                    help="write the vehicle file with the fitted values, each marked "
                         "identified or at its bound; only if the fit converged, every "
                         "residual is within fit.tolerance and every value is identifiable "
                         "(else exit 3 with the cause, and nothing is written)")
    sp.add_argument("--json", action="store_true")

    sp = add("scan", "steady-state response to a harmonic track over speed", cmd_scan)
    sp.add_argument("--model", choices=("classic", "coupling", "detailed"), default="coupling")
    sp.add_argument("--speeds", dest="speed_kmh", default="150:350:5", metavar="A:B:STEP")
    sp.add_argument("--at-speed", type=float, default=230.0, metavar="KMH",
                    help="detailed model only: the speed it is linearised at (default 230)")
    sp.add_argument("--wavelength", type=float, default=5.45, metavar="M")
    sp.add_argument("--amplitude", type=float, default=1e-3, metavar="M")
    sp.add_argument("--json", action="store_true")

    # saps damper (issue 13): the MR damper's loops and equivalent damping; logic in saps.mr_damper
    def cmd_damper(args):
        from . import mr_damper as mr
        cmds = None if args.commands is None else validate.value_list("commands", args.commands)
        if args.plot:
            validate.output_folder("plot", args.plot)
        res = mr.damper_characteristics(_vehicle(args), args.amplitude * 1e-3, args.frequency, cmds)
        paths = mr.plot_damper_loops(res, args.plot) if args.plot else []
        res.pop("loops")
        if args.json:
            _emit_json({**res, "plots": [str(p) for p in paths]})
        else:
            print(mr.format_characteristics(res) + "".join(f"\nwrote {p}" for p in paths))
        return 0

    sp = add("damper", "MR damper: force loops and equivalent damping per cycle", cmd_damper)
    sp.add_argument("--amplitude", type=float, default=0.7, metavar="MM",
                    help="stroke amplitude (default 0.7 mm, the 8-16 Hz operating point)")
    sp.add_argument("--frequency", type=float, default=12.0, metavar="HZ", help="default 12 Hz")
    sp.add_argument("--commands", metavar="V,V,...", help="coil commands (default 0..u_max in 5)")
    sp.add_argument("--plot", metavar="DIR", help="write the force loops to DIR/mr_damper_loops.png")
    sp.add_argument("--json", action="store_true", help="print one JSON object")
    return ap


def _quiet_stdout():
    """After a closed pipe: point stdout at /dev/null, so that the interpreter's
    final flush does not complain either."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    name = f"saps {args.command}"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            code = args.func(args)
            sys.stdout.flush()
        except BrokenPipeError:
            _quiet_stdout()
            return EXIT_PIPE
        except KeyboardInterrupt:
            print(f"{name}: interrupted", file=sys.stderr)
            return 130
        except SapsInputError as exc:
            if exc.source is None and exc.option is None:
                option = _option_of(args._parser, exc.key)
                if option:
                    exc.for_option(option)
            print(f"{name}: error: {exc}", file=sys.stderr)
            code = EXIT_INPUT
        except SimulationError as exc:
            print(f"{name}: simulation failed: {exc}", file=sys.stderr)
            code = EXIT_SIMULATION
        except ComputationError as exc:
            print(f"{name}: computation failed: {exc}", file=sys.stderr)
            code = EXIT_SIMULATION
        except SapsError as exc:
            print(f"{name}: error: {exc}", file=sys.stderr)
            code = EXIT_SIMULATION
    seen = set()
    for w in caught:
        msg = str(w.message)
        if msg not in seen:
            seen.add(msg)
            print(f"{name}: warning: {msg}", file=sys.stderr)
    return code


def main_entry():  # console script
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    main_entry()
