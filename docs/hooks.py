"""mkdocs hooks: the home page from README.md, and the configuration reference from the presets and PLAUSIBLE, so
that neither is written twice."""
from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _home() -> str:
    """README.md with its links rebased on docs/ (docs/x.md -> x.md, other files -> ../x)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")

    def fix(m: re.Match) -> str:
        label, target = m.group(1), m.group(2)
        if re.match(r"^[a-z]+://", target) or target.startswith("#"):
            return m.group(0)
        return f"{label}({target[len('docs/'):]})" if target.startswith("docs/") else f"{label}(../{target})"

    return re.sub(r"(!?\[[^\]]*\])\(([^)\s]+)\)", fix, text)


def _comments(preset: Path) -> dict[str, str]:
    """``section.key`` -> the comment after its value in a preset file."""
    out, section = {}, None
    for line in preset.read_text(encoding="utf-8").splitlines():
        top = re.match(r"^(\w+):\s*(#.*)?$", line)
        if top:
            section = top.group(1)
            continue
        item = re.match(r"^\s+(\w+):\s*[^#]*#\s*(.*)$", line)
        if item and section:
            out[f"{section}.{item.group(1)}"] = item.group(2).strip()
    return out


def config_reference() -> str:
    """Every key of the simulator's parameters and of the run: its value in the ``paper`` and ``dynamic`` presets,
    its plausible range and the preset's comment (unit and source)."""
    from agents.config import load_run_config
    from thz_uav.params import CONFIG_DIR, PLAUSIBLE

    paper, dynamic = load_run_config("paper").to_dict(), load_run_config("dynamic").to_dict()
    comments = _comments(CONFIG_DIR / "paper.yaml")
    comments.update({k: v for k, v in _comments(CONFIG_DIR / "dynamic.yaml").items() if k not in comments})
    lines = ["# Configuration reference", "",
             "Generated from the presets (`thz_uav/configs/paper.yaml`, `dynamic.yaml`) and "
             "`thz_uav.params.PLAUSIBLE` when the site is built. Override any key with `--set section.key=value`; "
             "a value outside its plausible range is refused unless the key is in `checks.unbounded`.", ""]

    def rows(prefix, a, b):
        for key, value in a.items():
            name = f"{prefix}{key}"
            if isinstance(value, dict):
                yield from rows(f"{name}.", value, (b or {}).get(key, {}))
            else:
                other = (b or {}).get(key, value)
                yield name, value, other

    by_section: dict[str, list[str]] = {}
    for name, value, other in rows("", paper, dynamic):
        section = name.split(".")[0] if "." in name else "run"
        lo_hi = PLAUSIBLE.get(name)
        plausible = f"[{lo_hi[0]:g}, {lo_hi[1]:g}]" if lo_hi else ""
        differs = "" if other == value else f"`{other}`"
        comment = re.sub(r"\s{2,}", " — ", comments.get(name, "")).replace("|", "\\|")
        by_section.setdefault(section, []).append(f"| `{name}` | `{value}` | {differs} | {plausible} | {comment} |")
    for section, body in by_section.items():
        lines += [f"## `{section}`", "", "| key | paper | dynamic (where it differs) | plausible range | unit, source |",
                  "|---|---|---|---|---|", *body, ""]
    return "\n".join(lines) + "\n"


def on_files(files, config):
    from mkdocs.structure.files import File

    files.append(File.generated(config, "index.md", content=_home()))
    files.append(File.generated(config, "config-reference.md", content=config_reference()))
    return files
