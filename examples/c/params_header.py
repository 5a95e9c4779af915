"""Write the C header of a model's parameter vector, so that the C example takes its values
from the config the Python package ships (it can never disagree with the model).

    python examples/c/params_header.py [CONFIG] --out build/example/model_params.h

CONFIG is a shipped model name or a TOML path (default kaul2019). The header defines
MODEL_TOPOLOGY (the topology's name, a string), MODEL_NPARAM and MODEL_PARAMS (an initialiser
in the order of <topology>_parameter_names, SI units).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import isoride
from isoride.core.output import write_text_atomic


def header(config: str) -> str:
    model = isoride.load(config)
    values = model.parameter_vector()
    rows = [f"    {v!r:>24},  /* {name} ({par.unit}) */"
            for v, name, par in zip(values.tolist(), model.parameter_names, model.topology.parameters)]
    guard = "ISORIDE_EXAMPLE_MODEL_PARAMS_H"
    return "\n".join([
        f"/* Parameter vector of {config} (topology {model.topology.name}), written by",
        " * examples/c/params_header.py from the config: do not edit. */",
        f"#ifndef {guard}", f"#define {guard}", "",
        f'#define MODEL_TOPOLOGY "{model.topology.name}"',
        f"#define MODEL_NPARAM {len(values)}",
        "#define MODEL_PARAMS { \\",
        *(r + " \\" for r in rows),
        "}", "", f"#endif /* {guard} */", ""])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", nargs="?", default="kaul2019")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out, header(args.config))


if __name__ == "__main__":
    main()
