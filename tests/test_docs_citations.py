"""
The repository's design reference is cited correctly (plain Python, no ROS).

* Every citation ``docs/equations.md X[.Y]`` (optionally ``section X``, ``§X``, followed by
  further sections ``, 4.1``, ``2.4-2.6``, ``1.7/1.11``, ``+ 1.8`` and qualifiers ``item N``,
  ``steps N-M``, ``Issue A``, ``"Sub-heading"``; or ``eq N``) resolves to a heading of
  docs/equations.md whose text starts with that number, and the qualifier to a numbered list
  item, an issue or a sub-heading inside that section.
* Every citation ``docs/ros-on-pip.md "Heading"`` / ``docs/ros-on-pip.md N`` /
  ``docs/ros-on-pip.md, recipe step N`` resolves to a heading of docs/ros-on-pip.md (and the
  step to a numbered list item under it).
* No file outside docs/ still cites the design notes that live outside the repository: the
  bare upper-case note names of the equation and ROS-on-pip notes, or a path into the shared
  design folder next to the clone. (When docs/architecture.md exists, the bare upper-case
  architecture note name is refused too.)
* Every markdown link in README.md and docs/*.md to a repository path points to an existing
  file or directory inside the repository, and an anchor to an existing heading.

Files scanned: what ``git ls-files --cached --others --exclude-standard`` lists (a walk of the
tree when git is not available), with a text suffix (.py, .md, .yaml, .txt, .msg, ...) or a
shebang under scripts/ and .ci/. A citation may wrap over two comment or docstring lines.
"""
from __future__ import annotations

import bisect
import re
import subprocess
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Optional

ROOT = Path(__file__).resolve().parents[1]
THIS = Path(__file__).resolve().relative_to(ROOT).as_posix()
DOCS = "docs"
EQUATIONS_DOC = "docs/equations.md"
ROS_ON_PIP_DOC = "docs/ros-on-pip.md"
ARCHITECTURE_DOC = "docs/architecture.md"

TEXT_SUFFIXES = {".py", ".md", ".yaml", ".yml", ".txt", ".msg", ".srv", ".cfg", ".ini", ".toml",
                 ".sh", ".bash", ".xml", ".rst", ".cmake", ".json"}
SCRIPT_DIRS = ("scripts", ".ci")
SKIP_DIRS = {".git", ".venv", "venv", "ros2_ws", "runs", "__pycache__", "build", "install", "log",
             ".pytest_cache", "node_modules"}

#: Every numbered heading docs/equations.md must have, in this order (the code cites them).
EQUATIONS_SECTIONS = (
    ["0", "1"] + [f"1.{i}" for i in range(1, 13)]
    + ["2"] + [f"2.{i}" for i in range(1, 9)]
    + ["3"] + [f"3.{i}" for i in range(1, 8)]
    + ["4"] + [f"4.{i}" for i in range(1, 4)]
    + ["5"])

# Built from pieces so that a mechanical rewrite of the citations elsewhere leaves this file
# alone (and this file never cites the old notes itself).
_EQ_NOTE = "EQUATIONS"
_PIP_NOTE = "ROS" + "_ON_" + "PIP"
_ARCH_NOTE = "ARCHITECTURE"
BARE_CITATIONS = (
    (re.compile(r"(?<![\w/])" + _EQ_NOTE + r"\b"), EQUATIONS_DOC),
    (re.compile(r"(?<![\w/])" + _PIP_NOTE + r"\b"), ROS_ON_PIP_DOC),
    (re.compile(r"(?:\.\./)+" + "shared" + r"/|/" + "shared" + r"/(?:design|seeds)\b"),
     "a file inside this repository (docs/)"),
)
BARE_ARCHITECTURE = (re.compile(r"(?<![\w/])" + _ARCH_NOTE + r"\.md\b"), ARCHITECTURE_DOC)


# --- files -------------------------------------------------------------------------------------

def _is_text(rel: str) -> bool:
    path = Path(rel)
    if any(part in SKIP_DIRS for part in path.parts[:-1]):
        return False
    if path.suffix.lower() in TEXT_SUFFIXES:
        return True
    if path.parts[0] in SCRIPT_DIRS and path.suffix == "":
        try:
            with open(ROOT / rel, "rb") as f:
                return f.read(2) == b"#!"
        except OSError:
            return False
    return False


@lru_cache(maxsize=1)
def repo_files() -> tuple[str, ...]:
    """Tracked and new (not ignored) text files, as paths relative to the repository root."""
    try:
        out = subprocess.run(
            ["git", "-C", str(ROOT), "ls-files", "-z", "--cached", "--others",
             "--exclude-standard"],
            capture_output=True, check=True, timeout=60).stdout.decode("utf-8", "surrogateescape")
        rels = {p for p in out.split("\0") if p}
    except (OSError, subprocess.SubprocessError):
        rels = set()
    if not rels:   # not a git checkout (e.g. a copied tree): walk it
        rels = {p.relative_to(ROOT).as_posix() for p in ROOT.rglob("*")
                if p.is_file()
                and not any(part in SKIP_DIRS for part in p.relative_to(ROOT).parts)}
    return tuple(sorted(r for r in rels if (ROOT / r).is_file() and _is_text(r)))


@lru_cache(maxsize=None)
def read(rel: str) -> str:
    return (ROOT / rel).read_text(encoding="utf-8", errors="replace")


def cited_files() -> list[str]:
    """Files whose citations are checked: every text file but this one."""
    return [r for r in repo_files() if r != THIS]


# --- markdown headings and sections ------------------------------------------------------------

_FENCE = re.compile(r"^[ \t]*(```|~~~)")
_HEADING = re.compile(r"^(#{1,6})[ \t]+(.*?)[ \t]*#*[ \t]*$")


@dataclass(frozen=True)
class Heading:
    level: int
    title: str
    line: int          # index into Doc.lines


class Doc:
    """A markdown file's headings (outside fenced code) and the body under each."""

    def __init__(self, rel: str) -> None:
        self.rel = rel
        self.lines = read(rel).splitlines()
        self.headings: list[Heading] = []
        fenced = False
        for i, line in enumerate(self.lines):
            if _FENCE.match(line):
                fenced = not fenced
                continue
            m = None if fenced else _HEADING.match(line)
            if m:
                self.headings.append(Heading(len(m.group(1)), m.group(2), i))

    def _body(self, k: int) -> str:
        h = self.headings[k]
        end = len(self.lines)
        for other in self.headings[k + 1:]:
            if other.level <= h.level:
                end = other.line
                break
        return "\n".join(self.lines[h.line:end])

    def numbered(self, number: str) -> Optional[str]:
        """Body of the heading whose title starts with ``number`` ("1.8 ...", "0. ...")."""
        pattern = re.compile(re.escape(number) + r"\.?(?=\s|$)")
        for k, h in enumerate(self.headings):
            if pattern.match(h.title):
                return self._body(k)
        return None

    def named(self, name: str) -> Optional[str]:
        """Body of the first heading whose text (number and markup stripped) contains ``name``."""
        want = _plain(name)
        for k, h in enumerate(self.headings):
            if want and want in _plain(re.sub(r"^\d+(?:\.\d+)*\.?\s+", "", h.title)):
                return self._body(k)
        return None

    def anchors(self) -> set[str]:
        """GitHub-style anchors of the headings (lower case, punctuation dropped, '-' for ' ')."""
        seen: dict[str, int] = {}
        out = set()
        for h in self.headings:
            title = _strip_markup(h.title).strip().lower()
            base = re.sub(r"[^\w\- ]", "", title).replace(" ", "-")
            n = seen.get(base, 0)
            seen[base] = n + 1
            out.add(base if n == 0 else f"{base}-{n}")
        return out


def _strip_markup(text: str) -> str:
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", text)     # [text](link) -> text
    return text.replace("`", "").replace("*", "")


def _plain(text: str) -> str:
    return " ".join(_strip_markup(text).replace("_", " ").casefold().split())


def has_list_item(body: str, n: int) -> bool:
    return re.search(rf"(?m)^[ \t]*{n}[.)][ \t]", body) is not None


@lru_cache(maxsize=None)
def doc(rel: str) -> Doc:
    return Doc(rel)


# --- citation parsing ---------------------------------------------------------------------------

# A line break, the next line's indentation and a comment leader count as one space, so that
# a citation wrapped over two lines of a comment or docstring is read whole.
_JOIN = re.compile(r"[ \t]*\r?\n[ \t]*(?:(?:#+|//|\*|--)[ \t]+)?")


class Joined:
    """Text with line breaks collapsed, and a map back to line numbers of the original."""

    def __init__(self, text: str) -> None:
        pieces, self._starts, self._orig = [], [], []
        pos = out = 0
        for m in _JOIN.finditer(text):
            chunk = text[pos:m.start()]
            self._starts.append(out)
            self._orig.append(pos)
            pieces.append(chunk + " ")
            out += len(chunk) + 1
            pos = m.end()
        self._starts.append(out)
        self._orig.append(pos)
        pieces.append(text[pos:])
        self.text = "".join(pieces)
        self._source = text

    def line(self, offset: int) -> int:
        """1-based line of the original text at ``offset`` of the joined text."""
        k = bisect.bisect_right(self._starts, offset) - 1
        orig = min(self._orig[k] + offset - self._starts[k], len(self._source))
        return self._source.count("\n", 0, orig) + 1


_NUM = r"(\d+(?:\.\d+)?)(?!\.?\d)(?![A-Za-z_])"
_DOTTED = r"(\d+\.\d+)(?!\.?\d)(?![A-Za-z_])"
_FIRST = re.compile(r"[ \t]*[,:]?[ \t]*(?:§[ \t]*|sections?[ \t]+|sec\.[ \t]*)?\(?[ \t]*" + _NUM)
_EQNUM = re.compile(r"[ \t]*[,:]?[ \t]*eqs?\.?[ \t]*(\d+)(?![\d.]\d)")
_CONT = re.compile(r"(?:[ \t]*\((?![^)\n]*\d\.\d)[^)\n]*\))?"    # skip "(case 1)"
                   r"[ \t]*(?:,|/|\+|&|and|-|–|to|\()[ \t]*"
                   r"(?:§[ \t]*|sections?[ \t]+)?" + _DOTTED)
_QUAL_LIST = re.compile(r"[ \t]+(items?|steps?)[ \t]+(\d+)(?![\w.])"
                        r"(?:[ \t]*(?:-|–|to|and|,)[ \t]*(\d+)(?![\w.]))?")
_QUAL_ISSUE = re.compile(r"[ \t]+(?i:issue)[ \t]+([A-Z])\b")
_QUAL_QUOTE = re.compile(r'[ \t]+"([^"\n]{2,80})"')


@dataclass(frozen=True)
class Ref:
    """One cited target: a section number (or an equation number) and an optional qualifier."""

    section: str                       # "1.8"; "" for an equation-number citation
    kind: str = ""                     # "" | "item" | "issue" | "quote" | "eq"
    values: tuple[str, ...] = ()       # list numbers, issue letter, quoted text, equation number

    def __str__(self) -> str:
        if self.kind == "eq":
            return f"eq {self.values[0]}"
        q = {"item": " item ", "issue": " Issue ", "quote": " "}.get(self.kind, "")
        vals = "-".join(self.values) if self.kind == "item" else (
            f'"{self.values[0]}"' if self.kind == "quote" else "".join(self.values))
        return f"{self.section}{q}{vals}" if self.kind else self.section


def _qualifier(text: str, pos: int) -> tuple[str, tuple[str, ...], int]:
    m = _QUAL_LIST.match(text, pos)
    if m:
        values = (m.group(2),) + ((m.group(3),) if m.group(3) else ())
        return "item", values, m.end()
    m = _QUAL_ISSUE.match(text, pos)
    if m:
        return "issue", (m.group(1),), m.end()
    m = _QUAL_QUOTE.match(text, pos)
    if m:
        return "quote", (m.group(1),), m.end()
    return "", (), pos


def parse_equations_refs(text: str, pos: int) -> list[Ref]:
    """The references that follow a ``docs/equations.md`` at ``pos`` (empty: the file only)."""
    m = _FIRST.match(text, pos)
    if not m:
        e = _EQNUM.match(text, pos)
        return [Ref("", "eq", (e.group(1),))] if e else []
    refs = []
    number, pos = m.group(1), m.end()
    while True:
        kind, values, pos = _qualifier(text, pos)
        refs.append(Ref(number, kind, values))
        m = _CONT.match(text, pos)
        if not m:
            return refs
        number, pos = m.group(1), m.end()


_PIP_REF = re.compile(
    r'[ \t]*[,:]?[ \t]*(?:"([^"\n]{2,80})"'
    r"|(?:§[ \t]*|sections?[ \t]+)?" + _NUM +
    r"|([A-Za-z]+(?:[ \t]+[A-Za-z]+){0,2})[ \t]+(?:steps?|items?)[ \t]+(\d+)(?![\w.]))")


def parse_ros_on_pip_ref(text: str, pos: int) -> Optional[tuple[str, str, Optional[int]]]:
    """("name" | "number", heading text or number, list item or None) after ``pos``, or None."""
    m = _PIP_REF.match(text, pos)
    if not m:
        return None
    if m.group(1):
        return "name", m.group(1), None
    if m.group(2):
        return "number", m.group(2), None
    return "name", m.group(3), int(m.group(4))


def citations(target: str):
    """(file, line, offset just after the mention in the joined text, Joined) of every mention
    of ``target`` in the cited files."""
    pattern = re.compile(r"(?<![\w/.-])" + re.escape(target) + r"(?![\w/-])")
    for rel in cited_files():
        source = read(rel)
        if target not in source:
            continue
        joined = Joined(source)
        for m in pattern.finditer(joined.text):
            yield rel, joined.line(m.start()), m.end(), joined


def _snippet(joined: Joined, end: int, target: str) -> str:
    return joined.text[max(0, end - len(target)):end + 40].strip()


def check_equations_ref(ref: Ref) -> Optional[str]:
    d = doc(EQUATIONS_DOC)
    if ref.kind == "eq":
        n = ref.values[0]
        return None if re.search(rf"\({n}'?\)", read(EQUATIONS_DOC)) else f"no equation ({n})"
    body = d.numbered(ref.section)
    if body is None:
        return f"no heading numbered {ref.section}"
    if ref.kind == "item":
        missing = [v for v in ref.values if not has_list_item(body, int(v))]
        if missing:
            return f"section {ref.section} has no numbered item {', '.join(missing)}"
        return None
    if ref.kind == "issue":
        ok = re.search(rf"(?i)\bissue {ref.values[0]}\b", body)
        return None if ok else f"section {ref.section} has no Issue {ref.values[0]}"
    if ref.kind == "quote":
        ok = _plain(ref.values[0]) in _plain(body)
        return None if ok else f'section {ref.section} does not contain "{ref.values[0]}"'
    return None


# --- tests: structure of the docs ---------------------------------------------------------------

def test_equations_has_every_numbered_section_in_order() -> None:
    assert (ROOT / EQUATIONS_DOC).is_file(), f"{EQUATIONS_DOC} is missing"
    numbers = []
    for h in doc(EQUATIONS_DOC).headings:
        m = re.match(r"(\d+(?:\.\d+)?)\.?(?=\s|$)", h.title)
        if m:
            numbers.append((m.group(1), h.level))
    assert [n for n, _ in numbers] == EQUATIONS_SECTIONS, (
        f"{EQUATIONS_DOC}: numbered headings {[n for n, _ in numbers]}, expected "
        f"{EQUATIONS_SECTIONS}")
    for number, level in numbers:   # "## 1 ..." for sections, "### 1.8 ..." for subsections
        assert level == (2 if "." not in number else 3), f"{EQUATIONS_DOC}: heading {number}"


def test_ros_on_pip_exists_with_headings() -> None:
    assert (ROOT / ROS_ON_PIP_DOC).is_file(), f"{ROS_ON_PIP_DOC} is missing"
    assert len(doc(ROS_ON_PIP_DOC).headings) >= 2


def test_citation_parser_reads_the_forms_the_code_uses() -> None:
    def refs(s: str) -> list[str]:
        return [str(r) for r in parse_equations_refs(s, 0)]

    assert refs(" 1.10 (case 1), 1.11 (defaults), 4.1 item 13 (feasibility).") == [
        "1.10", "1.11", "4.1 item 13"]
    assert refs(" section 0 and 4.2 item 1): the model") == ["0", "4.2 item 1"]
    assert refs(" 2.4-2.6: flatness") == ["2.4", "2.6"]
    assert refs(" (1.8, 1.11, 2.4, 2.8) or") == ["1.8", "1.11", "2.4", "2.8"]
    assert refs(" 1.9 steps 5-6):") == ["1.9 item 5-6"]
    assert refs(" 4.3 item 1, 4WS plant") == ["4.3 item 1"]
    assert refs(' 1.8 "Speed keeping") and') == ['1.8 "Speed keeping"']
    assert refs(" 1.5 issue B.") == ["1.5 Issue B"]
    assert refs(" 1.7/1.11 (which") == ["1.7", "1.11"]
    assert refs(" 2.7 + 1.8 speed law") == ["2.7", "1.8"]
    assert refs(" section 2 (2.1-2.6) and") == ["2", "2.1", "2.6"]
    assert refs(" eq 29), summing") == ["eq 29"]
    assert refs("'s default; SmoParams") == []
    assert refs(": [paper] = given") == []
    assert refs(" 1.11: dt = 1 ms") == ["1.11"]
    assert parse_ros_on_pip_ref(', "Executors and latency").', 0) == (
        "name", "Executors and latency", None)
    assert parse_ros_on_pip_ref(", recipe step 4). Idempotent", 0) == ("name", "recipe", 4)
    assert parse_ros_on_pip_ref(' "Bags").', 0) == ("name", "Bags", None)
    assert parse_ros_on_pip_ref(" 3 says", 0) == ("number", "3", None)
    assert parse_ros_on_pip_ref(").", 0) is None
    joined = Joined("see docs/equations.md\n# 2.2. Defaults")
    assert refs(joined.text[joined.text.index(".md") + 3:]) == ["2.2"]


# --- tests: citations ---------------------------------------------------------------------------

def test_every_citation_of_docs_equations_resolves() -> None:
    problems = []
    for rel, line, end, joined in citations(EQUATIONS_DOC):
        for ref in parse_equations_refs(joined.text, end):
            problem = check_equations_ref(ref)
            if problem:
                snippet = _snippet(joined, end, EQUATIONS_DOC)
                problems.append(f"{rel}:{line}: '{snippet}' -> {problem}")
    assert not problems, (f"{len(problems)} citation(s) of {EQUATIONS_DOC} do not resolve:\n"
                          + "\n".join(problems))


def test_every_citation_of_docs_ros_on_pip_resolves() -> None:
    d = doc(ROS_ON_PIP_DOC)
    problems = []
    for rel, line, end, joined in citations(ROS_ON_PIP_DOC):
        ref = parse_ros_on_pip_ref(joined.text, end)
        if ref is None:
            continue
        how, what, item = ref
        body = d.numbered(what) if how == "number" else d.named(what)
        if body is None:
            problem = f"no heading {'numbered' if how == 'number' else 'named'} {what!r}"
        elif item is not None and not has_list_item(body, item):
            problem = f"heading {what!r} has no numbered step/item {item}"
        else:
            continue
        problems.append(f"{rel}:{line}: '{_snippet(joined, end, ROS_ON_PIP_DOC)}' -> {problem}")
    assert not problems, (f"{len(problems)} citation(s) of {ROS_ON_PIP_DOC} do not resolve:\n"
                          + "\n".join(problems))


def test_no_file_cites_the_design_notes_outside_the_repository() -> None:
    rules = list(BARE_CITATIONS)
    if (ROOT / ARCHITECTURE_DOC).is_file():
        rules.append(BARE_ARCHITECTURE)
    problems = []
    for rel in cited_files():
        if rel.startswith(DOCS + "/"):
            continue   # docs/ may explain where its content came from
        text = read(rel)
        for pattern, instead in rules:
            for m in pattern.finditer(text):
                line = text.count("\n", 0, m.start()) + 1
                context = text[m.start():m.start() + 50].splitlines()[0]
                problems.append(f"{rel}:{line}: '{context}' -> cite {instead}")
    assert not problems, (
        f"{len(problems)} citation(s) of design notes a clone does not have:\n"
        + "\n".join(problems))


# --- tests: markdown links ----------------------------------------------------------------------

_LINK = re.compile(r"!?\[(?:[^\[\]\n]|\[[^\]\n]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_REF_DEF = re.compile(r"(?m)^[ \t]{0,3}\[[^\]\n]+\]:[ \t]*<?(\S+?)>?(?:[ \t]+\"[^\"]*\")?[ \t]*$")
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


def _markdown_files() -> list[str]:
    files = ["README.md"] + sorted(p.relative_to(ROOT).as_posix()
                                   for p in (ROOT / DOCS).glob("*.md"))
    return [f for f in files if (ROOT / f).is_file()]


def _without_code(text: str) -> str:
    out, fenced = [], False
    for line in text.splitlines():
        if _FENCE.match(line):
            fenced = not fenced
            out.append("")
            continue
        out.append("" if fenced else re.sub(r"`[^`\n]*`", lambda m: " " * len(m.group()), line))
    return "\n".join(out)


def test_markdown_links_point_to_existing_repository_files() -> None:
    problems = []
    for rel in _markdown_files():
        text = _without_code(read(rel))
        targets = [(m.start(), m.group(1)) for m in _LINK.finditer(text)]
        targets += [(m.start(), m.group(1)) for m in _REF_DEF.finditer(text)]
        for start, target in targets:
            line = text.count("\n", 0, start) + 1
            if _SCHEME.match(target):
                continue   # http(s), mailto: not a repository path
            path_part, _, anchor = target.partition("#")
            if path_part:
                resolved = ((ROOT / rel).parent / path_part).resolve()
                try:
                    inside = resolved.relative_to(ROOT.resolve()).as_posix()
                except ValueError:
                    problems.append(f"{rel}:{line}: ({target}) points outside the repository")
                    continue
                if not resolved.exists():
                    problems.append(f"{rel}:{line}: ({target}) does not exist")
                    continue
            else:
                inside = rel
            if anchor and inside.endswith(".md") and anchor not in doc(inside).anchors():
                problems.append(f"{rel}:{line}: ({target}) has no heading #{anchor}")
    assert not problems, "broken markdown links:\n" + "\n".join(problems)
