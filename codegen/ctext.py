"""A small C tokenizer, and the two edits we make to CasADi's output.

``silence_unused_parameters`` makes it build with ``-Wextra -Werror``;
``require_all_pointers`` drops the NULL checks of its inputs and outputs.

CasADi's generated C is regular: one function definition per block, the opening brace on
the signature line. The tokenizer keeps comments, strings and preprocessor lines whole,
so later rewrites (:mod:`codegen.floatify`) touch code only.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

_TOKEN = re.compile(
    r"""
    (?P<comment>/\*.*?\*/|//[^\n]*)
  | (?P<pp>^[ \t]*\#(?:[^\n\\]|\\.)*)
  | (?P<string>"(?:[^"\\\n]|\\.)*"|'(?:[^'\\\n]|\\.)*')
  | (?P<number>(?:\d|\.\d)(?:[eEpP][+-]|[0-9A-Za-z_.])*)
  | (?P<ident>[A-Za-z_]\w*)
  | (?P<space>\s+)
  | (?P<punct>.)
    """,
    re.VERBOSE | re.DOTALL | re.MULTILINE,
)


@dataclass(frozen=True)
class Token:
    """One token: ``kind`` is comment, pp, string, number, ident, space or punct."""

    kind: str
    text: str


def tokenize(source: str) -> list[Token]:
    """Split C source into tokens; joining their texts gives ``source`` back."""
    return [Token(m.lastgroup or "punct", m.group()) for m in _TOKEN.finditer(source)]


def join(tokens: list[Token]) -> str:
    """The source text of a token list."""
    return "".join(t.text for t in tokens)


def _code(tokens: list[Token], i: int) -> int:
    """Index of the next token at or after ``i`` that is not space or comment."""
    while i < len(tokens) and tokens[i].kind in ("space", "comment"):
        i += 1
    return i


def _match(tokens: list[Token], i: int, open_: str, close: str) -> int:
    """Index of the bracket that closes the one at ``i``."""
    depth = 0
    for j in range(i, len(tokens)):
        if tokens[j].text == open_:
            depth += 1
        elif tokens[j].text == close:
            depth -= 1
            if depth == 0:
                return j
    raise ValueError(f"unbalanced {open_!r} in C source")


def _param_names(params: list[Token]) -> list[str]:
    names, part = [], []
    for t in [*params, Token("punct", ",")]:
        if t.text == ",":
            idents = [p.text for p in part if p.kind == "ident"]
            if idents and idents != ["void"]:
                names.append(idents[-1])
            part = []
        elif t.kind not in ("space", "comment"):
            part.append(t)
    return names


def silence_unused_parameters(source: str) -> str:
    """Add ``(void)name;`` for every parameter a function definition does not use.

    CasADi's functions take ``(arg, res, iw, w, mem)`` whether they need them or not,
    which ``-Wextra -Werror`` rejects. Only top-level definitions are touched.
    """
    toks = tokenize(source)
    out: list[Token] = []
    i, depth = 0, 0
    linkage: list[int] = []  # depths of extern "C" { ... } blocks, which are not bodies
    while i < len(toks):
        t = toks[i]
        if t.kind == "string" and t.text == '"C"':
            b = _code(toks, i + 1)
            if b < len(toks) and toks[b].text == "{":
                out.extend(toks[i : b + 1])
                linkage.append(depth)
                i = b + 1
                continue
        if t.text == "}" and linkage and linkage[-1] == depth:
            linkage.pop()
            out.append(t)
            i += 1
            continue
        if depth == 0 and t.kind == "ident":
            j = _code(toks, i + 1)
            if j < len(toks) and toks[j].text == "(":
                k = _match(toks, j, "(", ")")
                b = _code(toks, k + 1)
                if b < len(toks) and toks[b].text == "{":
                    end = _match(toks, b, "{", "}")
                    used = {x.text for x in toks[b + 1 : end] if x.kind == "ident"}
                    unused = [n for n in _param_names(toks[j + 1 : k]) if n not in used]
                    out.extend(toks[i : b + 1])
                    if unused:
                        out.append(Token("space", " " + " ".join(f"(void){n};" for n in unused)))
                    i = b + 1
                    depth = 1
                    continue
        if t.text == "{":
            depth += 1
        elif t.text == "}":
            depth -= 1
        out.append(t)
        i += 1
    return join(out)


_ARG_READ = re.compile(r"arg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0")
_RES_WRITE = re.compile(r"if \(res\[(\d+)\]!=0\) res\[\1\]")


def require_all_pointers(source: str) -> tuple[str, int]:
    """Drop the NULL checks of every input read and output write.

    CasADi's generated function treats a NULL input as zeros and skips a NULL output:
    each read is ``arg[i]? arg[i][j] : 0`` and each write ``if (res[i]!=0) res[i][j]=``.
    Our C API always passes every pointer, so the checks are dead code; on a
    Cortex-M4F they cost about a quarter of the kernel's flash and a tenth of its
    instructions. After this edit the kernel requires every pointer (documented in
    the generated README). Returns the new text and the number of checks removed.
    """
    out, reads = _ARG_READ.subn(r"arg[\1][\2]", source)
    out, writes = _RES_WRITE.subn(r"res[\1]", out)
    return out, reads + writes
