"""``hdfx farm plan STAGE OUT --frames SPEC --chunk N [render flags]``: the chunks of a
range as shell commands, one a line, and an Open Job Description job template for queues
(Deadline, AWS Deadline Cloud, ...), without rendering anything.

Every chunk command renders ``--frames`` of its chunk with ``--planFrames`` the whole
range (so its frames are the bits of a single run) and ``--skip-existing`` (so a re-queued
task resumes). The template (OpenJD 2023-09) has one step whose task parameter ``Frames``
holds each chunk's frame spec; job parameters ``Stage`` and ``Output`` default to the
planned paths. ``openjd.model`` validates it before it is written.
"""
from __future__ import annotations

import os
import shlex

from hdfx.errors import HdfxError

#: render flags that are the plan's own, not copied into the chunk commands.
_PLAN_ONLY = {"--chunk", "--template", "--frames", "-f", "--planFrames", "--hdfx",
              # a whole range's products: per chunk they would be partial or overwritten
              "--movie", "--contactSheet", "--stats", "--fps", "--movieCodec",
              "--thumbWidth"}
_FILE_VALUES = {"--sessionLayer", "--override", "--ocioConfig"}
_PLAN_ONLY_NOARG = {"--skip-existing"}


def add_parser(sub) -> None:
    from hdfx.cli import add_render_arguments

    farm = sub.add_parser("farm", help="split a render into chunks for a queue")
    fsub = farm.add_subparsers(dest="farm_command", required=True)
    p = fsub.add_parser("plan", help="print chunk commands and write an Open Job "
                        "Description template; renders nothing",
                        description="Print one `hdfx render` command per chunk of the range "
                        "and write an Open Job Description job template running them.")
    add_render_arguments(p)
    p.add_argument("--chunk", type=int, required=True, metavar="N", help="frames per chunk")
    p.add_argument("--template", metavar="FILE.json|FILE.yaml",
                   help="where the OpenJD job template goes (default: job.template.json "
                   "beside the output)")
    p.add_argument("--hdfx", default="hdfx", metavar="CMD",
                   help="the command that runs hdfx on the render nodes (default hdfx)")


def chunk_specs(frames: list[float], size: int) -> list[str]:
    """FrameSpecs of consecutive chunks of ``size`` frames (a chunk whose frames are evenly
    spaced is one ``a:bxs`` item, otherwise a comma list)."""
    specs = []
    for k in range(0, len(frames), size):
        part = frames[k:k + size]
        specs.append(_spec(part))
    return specs


def _num(f: float) -> str:
    return f"{f:g}" if float(f) != int(f) else str(int(f))


def _spec(part: list[float]) -> str:
    if len(part) == 1:
        return _num(part[0])
    steps = {round(b - a, 9) for a, b in zip(part, part[1:])}
    if len(steps) == 1:
        step = steps.pop()
        if step > 0:
            tail = "" if step == 1 else f"x{_num(step)}"
            return f"{_num(part[0])}:{_num(part[-1])}{tail}"
    return ",".join(_num(f) for f in part)


def run_plan(args) -> int:
    from hdfx.output.frames import parse_frame_spec
    from hdfx.output.paths import OutputPattern

    if args.chunk < 1:
        raise HdfxError(f"--chunk must be >= 1, got {args.chunk}")
    if not args.frames:
        raise HdfxError("farm plan needs --frames (the range to split)")
    frames = parse_frame_spec(args.frames)
    OutputPattern(args.output).validate(frames)
    stage, output = os.path.abspath(args.stage), os.path.abspath(args.output)
    if not os.path.isfile(stage):
        raise HdfxError(f"stage not found: {args.stage}")
    flags = _render_flags(args)
    specs = chunk_specs(frames, args.chunk)
    base = shlex.split(args.hdfx)
    for spec in specs:
        cmd = base + ["render", stage, output, "--frames", spec, "--planFrames", args.frames,
                      "--skip-existing"] + flags
        print(shlex.join(cmd))
    template = job_template(base, stage, output, args.frames, specs, flags)
    validate_template(template)
    path = args.template or os.path.join(os.path.dirname(output), "job.template.json")
    from hdfx.cli import _write_json_atomic

    if path.lower().endswith((".yaml", ".yml")):
        _write_yaml(path, template)
    else:
        _write_json_atomic(path, template)
    import sys

    print(f"hdfx: {len(specs)} chunk(s) of up to {args.chunk} frame(s); OpenJD template "
          f"{path}", file=sys.stderr)
    return 0


def _render_flags(args) -> list[str]:
    """The render flags given on the command line, in their order, without the plan's."""
    argv = list(getattr(args, "argv", []))
    # argv: farm plan [flags and positionals...]; drop the two words and the positionals.
    try:
        argv = argv[argv.index("plan") + 1:]
    except ValueError:
        pass
    takes_value = _value_flags()
    out, i, positionals = [], 0, 0
    while i < len(argv):
        a = argv[i]
        name = a.split("=", 1)[0]
        if not a.startswith("-") or a == "-":
            positionals += 1
            i += 1
            continue
        nargs = takes_value.get(name, 0)
        if name in _PLAN_ONLY or name in _PLAN_ONLY_NOARG:
            i += 1 + (0 if "=" in a else nargs)
            continue
        if name in _FILE_VALUES:        # made absolute: the nodes run in other folders
            value = a.split("=", 1)[1] if "=" in a else (argv[i + 1] if i + 1 < len(argv)
                                                          else "")
            if os.path.exists(value):
                value = os.path.abspath(value)
            out.extend([name, value])
            i += 1 if "=" in a else 2
            continue
        out.append(a)
        if "=" not in a:
            j = i + 1
            if nargs == "+":
                while j < len(argv) and not argv[j].startswith("-"):
                    out.append(argv[j])
                    j += 1
            else:
                out.extend(argv[j:j + nargs])
                j += nargs
            i = j
        else:
            i += 1
    return out


def _value_flags() -> dict:
    """Render flag -> how many values it takes (0, 1 or '+')."""
    import argparse

    from hdfx.cli import add_render_arguments

    p = argparse.ArgumentParser(add_help=False)
    add_render_arguments(p)
    for extra in ("--chunk", "--template", "--hdfx"):
        p.add_argument(extra)
    out = {}
    for action in p._actions:
        n = 0 if action.nargs == 0 else ("+" if action.nargs in ("+", "*") else 1)
        for s in action.option_strings:
            out[s] = n
    return out


def job_template(base: list[str], stage: str, output: str, frames: str, specs: list[str],
                 flags: list[str]) -> dict:
    command = base[0]
    args = base[1:] + ["render", "{{Param.Stage}}", "{{Param.Output}}",
                       "--frames", "{{Task.Param.Frames}}", "--planFrames", frames,
                       "--skip-existing", "--log-format", "json"] + flags
    return {
        "specificationVersion": "jobtemplate-2023-09",
        "name": f"hdfx {os.path.basename(stage)} {frames}",
        "parameterDefinitions": [
            {"name": "Stage", "type": "PATH", "objectType": "FILE", "dataFlow": "IN",
             "default": stage, "description": "the USD stage"},
            {"name": "Output", "type": "STRING", "default": output,
             "description": "output image path; # runs are the frame number"},
        ],
        "steps": [{
            "name": "Render",
            "parameterSpace": {"taskParameterDefinitions": [
                {"name": "Frames", "type": "STRING", "range": specs}]},
            "script": {
                "actions": {"onRun": {"command": command, "args": args}},
            },
        }],
    }


def validate_template(template: dict):
    """The template decoded by openjd.model and instantiated as a job (raises on error)."""
    from openjd.model import DecodeValidationError, create_job, decode_job_template

    try:
        decoded = decode_job_template(template=template)
        return create_job(job_template=decoded, job_parameter_values={})
    except DecodeValidationError as exc:    # pragma: no cover - a bug in job_template
        raise HdfxError(f"the OpenJD template does not validate: {exc}") from None


def _write_yaml(path: str, template: dict) -> None:
    try:
        import yaml
    except ImportError:
        raise HdfxError("--template FILE.yaml needs PyYAML; use a .json name") from None
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    tmp = os.path.join(folder, f".{os.path.basename(path)}.tmp-{os.getpid()}")
    with open(tmp, "w") as f:
        yaml.safe_dump(template, f, sort_keys=False)
    os.replace(tmp, path)


__all__ = ["add_parser", "chunk_specs", "job_template", "run_plan", "validate_template"]
