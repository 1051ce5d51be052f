"""Regenerate the key tables of docs/cases.md from the spec: python tools/cases_doc.py"""

from pathlib import Path

from cases.spec import SECTIONS, all_keys, key_doc

DOC = Path(__file__).resolve().parent.parent / "docs" / "cases.md"
BEGIN, END = "<!-- keys: begin -->", "<!-- keys: end -->"


def key_tables() -> str:
    """One markdown table per section: key, unit, default, meaning and allowed values."""
    lines = []
    for sec in SECTIONS:
        lines += [f"## [{sec}]", "", "| key | unit | default | meaning |", "|---|---|---|---|"]
        for k in all_keys():
            if not k.startswith(sec + "."):
                continue
            m = key_doc(k)
            rules = []
            if m["choices"]:
                rules.append(" \\| ".join(m["choices"]))
            if m["min"] is not None:
                rules.append((">" if m["min_open"] else ">=") + f" {m['min']:g}")
            if m["max"] is not None:
                rules.append(f"<= {m['max']:g}")
            doc = m["doc"].replace("|", "\\|") + (f" ({', '.join(rules)})" if rules else "")
            default = f'"{m["default"]}"' if isinstance(m["default"], str) else repr(m["default"])
            lines.append(f"| `{k}` | {m['unit']} | `{default}` | {doc} |")
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    text = DOC.read_text()
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    DOC.write_text(f"{head}{BEGIN}\n{key_tables()}\n{END}{tail}")


if __name__ == "__main__":
    main()
