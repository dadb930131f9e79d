"""`cptmarl presets`: list the paper's presets (Table 1 rows) or print one as a config file."""

from __future__ import annotations

import argparse
import json


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "presets",
        help="list the paper's presets (Table 1) or print one",
        description=(
            "List the named presets (every row of the paper's Table 1 with its experiment), "
            "or print one as YAML to use as the base of your own config "
            "(write `preset: NAME` in your file, or edit the printed copy)."
        ),
    )
    parser.add_argument("name", nargs="?", help="print this preset as YAML")
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from cptmarl.training import presets, yamlio

    if args.name is not None:
        data = presets.get_preset(args.name)
        if args.json:
            print(json.dumps(data, indent=2))
        else:
            print(yamlio.dumps(data, width=100), end="")
        return 0
    rows = []
    for name in presets.list_presets():
        data = presets.get_preset(name)
        rows.append(data)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for data in rows:
        ref = data.get("paper_ref", {})
        prov = ref.get("provenance", {})
        print(f"{data['name']}")
        print(f"  {data.get('description', '')}")
        print(
            f"  env={data.get('env')} {_kwargs(data.get('env_kwargs', {}))}"
            f" variant={data.get('variant', 'maddpg')}"
            + (f" visibility={data['visibility']}" if "visibility" in data else "")
        )
        for line in presets.agents_summary(data.get("agents", "neutral")):
            print(f"  {line}")
        print(
            f"  budget: {data.get('iterations')} it x {data.get('num_envs')} envs x "
            f"{data.get('steps_per_iteration')} steps, {data.get('updates_per_iteration')} "
            f"updates x batch {data.get('batch_size')}, seeds {data.get('seeds')}"
        )
        print(f"  paper: Table 1 row '{ref.get('table1_row', '')}', {ref.get('figure', '')}")
        print(
            f"  provenance: CPT parameters: {prov.get('cpt_params', '?')}; {prov.get('setup', '')}"
        )
        print()
    return 0


def _kwargs(kwargs: dict) -> str:
    return " ".join(f"{k}={v}" for k, v in kwargs.items())
