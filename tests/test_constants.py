"""The paper's constants live in gfm_env/paper.py alone; every other module names them."""

import io
import tokenize
from pathlib import Path

import pytest

from gfm_env import paper

ROOT = Path(__file__).resolve().parents[1]
# The constants the package must name (generic values such as the weights 1, 6 and 35, or
# a sample gain like 0.011, would match unrelated numbers).
NUMBERS = {paper.REFERENCE_MP, *paper.MP_RANGE, paper.J_REFERENCE, paper.WEIGHTS["R_max"]}
NAMES = {b for lines in paper.TOPOLOGIES.values() for b in lines}


def code_literals(path: Path) -> list[tuple[int, str]]:
    """(line, literal) of every number and string token in the code (docstrings and comments excluded)."""
    out, previous = [], tokenize.NEWLINE
    for tok in tokenize.generate_tokens(io.StringIO(path.read_text()).readline):
        if tok.type == tokenize.NUMBER:
            out.append((tok.start[0], tok.string))
        elif tok.type == tokenize.STRING and previous not in (tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT,
                                                              tokenize.NL):
            out.append((tok.start[0], tok.string))  # not a docstring (those stand alone on their line)
        if tok.type not in (tokenize.COMMENT, tokenize.NL):
            previous = tok.type
    return out


@pytest.mark.parametrize("path", sorted(p.relative_to(ROOT) for folder in ("gfm_env", "agents", "scripts")
                                        for p in (ROOT / folder).rglob("*.py") if p.name != "paper.py"),
                         ids=str)
def test_no_paper_constant_is_restated(path):
    found = []
    for line, literal in code_literals(ROOT / path):
        if (literal[0].isdigit() or literal[0] == ".") and not literal.lower().startswith(("0x", "0o", "0b")):
            if complex(literal.replace("_", "")) in NUMBERS:
                found.append((line, literal))
        elif literal.strip("\"'") in NAMES:
            found.append((line, literal))
    assert not found, f"{path} restates paper constants {found}; use gfm_env.paper"
