#!/usr/bin/python3
"""Runs the examples of README.md and tools/sim/scenarios/README.md, and checks that the README's
tools table and the command-line help agree with the binaries, and that the binaries and tests
the prose names exist (issue 17, "Make it stay true").

Every fenced code block in those files carries a marker on the line before it (an HTML comment,
invisible in the rendered page), tests/docs/README.md has the grammar:

  <!-- example: run [needs-data] [timeout=S] -->   one shell, the lines one after another
  <!-- example: shells [duration=S] -->            one shell per line, all at once (below)
  <!-- example: synopsis PROGRAM -->               the options in the block = PROGRAM --help's
  <!-- example: not run: WHY -->                   listed with WHY, not run

A block without a marker fails the listing: whoever adds an example says whether it runs.

A command line is judged by its exit code (0) and by its trailing comment: every "quoted" text
in it must appear in what the command printed (stdout and stderr).

How the examples' paths are made to run here (the same for every block, never per command):
  * the working directory is a scratch repository root: every top-level entry of the source tree
    linked in, `build` linked to this build directory, `../shared/data` linked to the shared data,
    and `config/` a copy of the repository's, so relative paths resolve as from the repository
    root and what an example writes stays in the scratch directory;
  * `relazy`, `relazy-sim`, `relazy-map` as a command are this build's (its directory first in
    PATH);
  * names of machine-wide resources, in the commands and in the copied configurations: `/tmp/`
    becomes the scratch directory's tmp/, the shared-memory ring `shm:relazy-sim` one of this
    run's own, and the UDP CAN ports 20000/20001 two free ones; a relazy-sim option whose default
    (from relazy-sim --help) names one of them is passed explicitly with the new name, so an
    example runs beside a demo or another test without sharing its camera, GNSS or drives.
  * `shells` blocks: the lines start in order, 2 s apart (as a user types them into their
    shells); the first is the one that ends by itself (relazy-sim; duration=S adds
    `--duration S`, its own option, to keep the test short); when it has ended the others get
    SIGINT, as a user's Ctrl-C, and must then exit 0 within 20 s.

Exit code 0: all checks passed (blocks that need the shared data are skipped, saying so, when it
is absent); 1: a check failed; 2: bad arguments.
"""
import argparse
import fnmatch
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

DOCS = ["README.md", "tools/sim/scenarios/README.md"]
MARKER = re.compile(r"^<!--\s*example:\s*(.*?)\s*-->\s*$")
FENCE = re.compile(r"^(```+|~~~+)(.*)$")
PROGRAMS = ("relazy", "relazy-sim", "relazy-map")
REPO_PATH = r"(src|tools|tests|config|estimator|hal|control|cmake)/[^\s<>*]+"


class Block:
    def __init__(self, doc, line, marker, lines):
        self.doc, self.line, self.marker, self.lines = doc, line, marker, lines
        self.kind, self.args, self.why = None, {}, ""
        if marker is None:
            return
        if marker.startswith("not run:"):
            self.kind, self.why = "not run", marker[len("not run:"):].strip()
            return
        words = marker.split()
        self.kind = words[0] if words else ""
        for w in words[1:]:
            k, _, v = w.partition("=")
            self.args[k] = v

    def where(self):
        return f"{self.doc}:{self.line}"

    def first(self):
        return next((l.strip() for l in self.lines if l.strip()), "")


def read_blocks(source):
    blocks = []
    for doc in DOCS:
        with open(os.path.join(source, doc), encoding="utf-8") as f:
            text = f.read().splitlines()
        i = 0
        while i < len(text):
            m = FENCE.match(text[i])
            if not m:
                i += 1
                continue
            fence, start = m.group(1), i
            j = i + 1
            while j < len(text) and not text[j].startswith(fence):
                j += 1
            prev = start - 1
            while prev >= 0 and not text[prev].strip():
                prev -= 1
            mm = MARKER.match(text[prev]) if prev >= 0 else None
            blocks.append(Block(doc, start + 1, mm.group(1) if mm else None, text[start + 1:j]))
            i = j + 1
    return blocks


def prose(text):
    """The text without its fenced blocks (their ``` would pair with the prose's backticks)."""
    out, fence = [], None
    for line in text.splitlines():
        m = FENCE.match(line)
        if fence:
            if line.startswith(fence):
                fence = None
        elif m:
            fence = m.group(1)
        else:
            out.append(line)
    return "\n".join(out)


def commands(lines):
    """(command, [expected texts]) per command line; `\\` continues a line, and a line that is
    only a comment adds its quoted texts to the command before it."""
    out, cur = [], ""
    for raw in lines:
        line = raw.rstrip()
        if not line.strip():
            continue
        if not cur and line.lstrip().startswith("#"):
            if out:
                out[-1][1].extend(re.findall(r'"([^"]*)"', line))
            continue
        if line.endswith("\\"):
            cur += line[:-1] + " "
            continue
        cur += line
        code, comment = split_comment(cur)
        out.append((code.strip(), re.findall(r'"([^"]*)"', comment)))
        cur = ""
    return out


def split_comment(line):
    """The command and its trailing comment (a # after a blank, outside quotes)."""
    quote = None
    for k, c in enumerate(line):
        if quote:
            if c == quote:
                quote = None
        elif c in "'\"":
            quote = c
        elif c == "#" and (k == 0 or line[k - 1] in " \t"):
            return line[:k], line[k + 1:]
    return line, ""


def free_udp_ports(n):
    socks, ports = [], []
    for _ in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        socks.append(s)
        ports.append(s.getsockname()[1])
    for s in socks:
        s.close()
    return ports


class Scratch:
    """The scratch repository root and the substitutions of machine-wide names."""

    def __init__(self, source, build, data):
        self.dir = tempfile.mkdtemp(prefix="relazy-docs.")
        self.root = os.path.join(self.dir, "repo")
        self.tmp = os.path.join(self.dir, "tmp")
        os.makedirs(self.root)
        os.makedirs(self.tmp)
        os.makedirs(os.path.join(self.dir, "shared"))
        if data:
            os.symlink(data, os.path.join(self.dir, "shared", "data"))
        a, b = free_udp_ports(2)
        self.subs = [
            ("/tmp/", self.tmp + "/"),
            ("shm:relazy-sim", f"shm:relazy-docs-{os.getpid()}"),
            ("udp:20000:127.0.0.1:20001", f"udp:{a}:127.0.0.1:{b}"),
            ("udp:20001:127.0.0.1:20000", f"udp:{b}:127.0.0.1:{a}"),
        ]
        for name in os.listdir(source):
            if name in ("build", "config", ".git") or name.startswith("build-"):
                continue
            os.symlink(os.path.join(source, name), os.path.join(self.root, name))
        os.symlink(build, os.path.join(self.root, "build"))
        shutil.copytree(os.path.join(source, "config"), os.path.join(self.root, "config"))
        for d, _, files in os.walk(os.path.join(self.root, "config")):
            for f in files:
                p = os.path.join(d, f)
                with open(p, encoding="utf-8") as fh:
                    text = fh.read()
                with open(p, "w", encoding="utf-8") as fh:
                    fh.write(self.substitute(text))
        self.env = dict(os.environ, PATH=build + os.pathsep + os.environ.get("PATH", ""))

    def substitute(self, text):
        for old, new in self.subs:
            text = text.replace(old, new)
        return text

    def close(self):
        shutil.rmtree(self.dir, ignore_errors=True)


def program_of(cmd):
    try:
        words = shlex.split(cmd)
    except ValueError:
        return None
    return os.path.basename(words[0]) if words else None


def help_text(build, argv):
    r = subprocess.run([os.path.join(build, argv[0])] + argv[1:] + ["--help"],
                       capture_output=True, text=True, timeout=30)
    return r.stdout + r.stderr


def help_sections(text):
    """{section: [entries]} of a CLI11 help text (Options:, Positionals:, Subcommands:); an
    entry is its first line (stripped), then "\\n" and its wrapped description lines joined."""
    sections, cur = {}, None
    for line in text.splitlines():
        if re.match(r"^[A-Z][A-Za-z ]*:\s*$", line):
            cur = line.strip()[:-1]
            sections[cur] = []
        elif cur and line.startswith("  ") and not line.startswith("   ") and line.strip():
            sections[cur].append(line.strip() + "\n")
        elif cur and line.startswith("   ") and sections[cur]:
            sections[cur][-1] += " " + line.strip()
    return sections


def option_names(build, program):
    names = set()
    for entry in help_sections(help_text(build, [program])).get("Options", []):
        for name in parse_option(entry)[0]:
            if name.startswith("--") and name != "--help":
                names.add(name)
    return names


def parse_option(entry):
    """A CLI11 (2.1) option entry of help_sections: its names, its type (None for a flag), its
    default (None when the help shows none), whether it is required, and its description. The
    first line is NAMES TYPE[=DEFAULT] [REQUIRED] [Excludes: ...], padded to the description's
    column (or alone on its line when longer); TYPE may hold blanks ("INT:INT in [2 - 16]")."""
    first, _, rest = entry.partition("\n")
    opts, _, desc = first.partition("  ")
    names, _, tail = opts.partition(" ")
    m = re.match(r"^(?P<type>[A-Z][^=]*?)(?:=(?P<default>\S+))?(?: (?:REQUIRED|\.\.\.|Excludes:"
                 r"|Needs:|x \d).*)?$", tail)
    type_name = m.group("type") if tail and m else None
    default = m.group("default") if tail and m else None
    return (names.split(","), type_name, default, " REQUIRED" in " " + tail,
            (desc + " " + rest).strip())


def option_defaults(build, program):
    """{--option: default} for the options whose help shows a default (TYPE=DEFAULT)."""
    out = {}
    for entry in help_sections(help_text(build, [program])).get("Options", []):
        names, _, default, _, _ = parse_option(entry)
        if default is not None:
            out.update({n: default for n in names if n.startswith("--")})
    return out


class Runner:
    def __init__(self, args):
        self.a = args
        self.failures, self.skipped, self.log = [], [], []

    def fail(self, what):
        self.failures.append(what)
        print("FAIL " + what, flush=True)

    # ---- the blocks ------------------------------------------------------------------------

    def prepare(self, block, cmd, scratch):
        """The command as it runs here (the substitutions in the module's docstring)."""
        cmd = scratch.substitute(cmd)
        if program_of(cmd) == "relazy-sim":
            given = set(re.findall(r"(--[a-z-]+)", cmd))
            for opt, default in option_defaults(self.a.build, "relazy-sim").items():
                new = scratch.substitute(default)
                if new != default and opt not in given:
                    cmd += f" {opt} {shlex.quote(new)}"
        return cmd

    def check_output(self, block, cmd, code, out, expected, ok_codes=(0,)):
        good = True
        if code not in ok_codes:
            self.fail(f"{block.where()}: `{cmd}` exited {code}")
            good = False
        for text in expected:
            if text not in out:
                self.fail(f"{block.where()}: `{cmd}` did not print \"{text}\"")
                good = False
        if not good:
            tail = "\n".join(out.splitlines()[-25:])
            print(f"---- output of `{cmd}` (last 25 lines)\n{tail}\n----", flush=True)
        return good

    def run_block(self, block, scratch):
        timeout = float(block.args.get("timeout", 300))
        for cmd, expected in commands(block.lines):
            real = self.prepare(block, cmd, scratch)
            t0 = time.monotonic()
            try:
                r = subprocess.run(["bash", "-o", "pipefail", "-c", real], cwd=scratch.root,
                                   env=scratch.env, capture_output=True, text=True,
                                   errors="replace", timeout=timeout)
                code, out = r.returncode, r.stdout + r.stderr
            except subprocess.TimeoutExpired as e:
                code = f"nothing: killed after {timeout:.0f} s"
                out = (e.stdout or b"").decode(errors="replace") if isinstance(
                    e.stdout, bytes) else (e.stdout or "")
            ok = self.check_output(block, cmd, code, out, expected)
            self.report(ok, time.monotonic() - t0, cmd, real)
            if not ok:
                return

    @staticmethod
    def report(ok, seconds, cmd, real):
        print(f"  {'ok  ' if ok else 'FAIL'} {seconds:5.1f} s  {cmd}", flush=True)
        if real != cmd:
            print(f"               as run: {real}", flush=True)

    def run_shells(self, block, scratch):
        cmds = commands(block.lines)
        duration = block.args.get("duration")
        procs, logs, reals = [], [], []
        t0 = time.monotonic()
        try:
            for k, (cmd, _) in enumerate(cmds):
                real = self.prepare(block, cmd, scratch)
                if k == 0 and duration:
                    real += f" --duration {duration}"
                reals.append(real)
                log = open(os.path.join(scratch.dir, f"shell-{block.line}-{k}.log"), "w+")
                logs.append(log)
                procs.append(subprocess.Popen(["bash", "-c", "exec " + real], cwd=scratch.root,
                                              env=scratch.env, stdout=log,
                                              stderr=subprocess.STDOUT, start_new_session=True))
                if k + 1 < len(cmds):
                    time.sleep(2)
            limit = float(duration or 60) + 60
            try:
                procs[0].wait(timeout=limit)
            except subprocess.TimeoutExpired:
                self.fail(f"{block.where()}: `{cmds[0][0]}` still running after {limit:.0f} s")
            for p in procs[1:]:
                if p.poll() is None:
                    os.killpg(p.pid, signal.SIGINT)
            for p in procs:
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait()
        finally:
            for p in procs:
                if p.poll() is None:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait()
        for (cmd, expected), p, log, real in zip(cmds, procs, logs, reals):
            log.seek(0)
            out = log.read()
            log.close()
            ok = self.check_output(block, cmd, p.returncode, out, expected)
            self.report(ok, time.monotonic() - t0, cmd, real)

    def run_synopsis(self, block):
        program = next(iter(block.args), None)
        if program not in PROGRAMS:
            self.fail(f"{block.where()}: 'synopsis' names no program of {', '.join(PROGRAMS)}")
            return
        text = " ".join(block.lines)
        shown = set(re.findall(r"(--[a-z][a-z-]*)", text))
        actual = option_names(self.a.build, program)
        for name in sorted(actual - shown):
            self.fail(f"{block.where()}: {program} --help has {name}, the synopsis does not")
        for name in sorted(shown - actual):
            self.fail(f"{block.where()}: the synopsis has {name}, {program} --help does not")
        print(f"  {program}: {len(actual)} options, synopsis {len(shown)}", flush=True)

    # ---- relazy --help against the README's tools table ------------------------------------

    def command_tree(self, argv=("relazy",)):
        """The leaf subcommands of relazy, as word tuples: ('run',), ('gnss', 'decode')."""
        subs = help_sections(help_text(self.a.build, list(argv))).get("Subcommands", [])
        leaves = []
        for entry in subs:
            name = entry.split()[0]
            below = self.command_tree(argv + (name,))
            leaves += below if below else [argv[1:] + (name,)]
        return leaves

    def check_tools_table(self):
        """The commands the README's tools table names (`relazy gnss decode ...`,
        `build/relazy-map info\\|export ...`) and the subcommands relazy --help and relazy-map
        --help list are the same; returns relazy's."""
        with open(os.path.join(self.a.source, "README.md"), encoding="utf-8") as f:
            text = f.read()
        m = re.search(r"^## Tools\n(.*?)(?=^## )", text, re.S | re.M)
        if not m:
            self.fail("README.md: no '## Tools' section")
            return []
        table = {"relazy": set(), "relazy-map": set()}
        for row in m.group(1).splitlines():
            if not row.startswith("|"):
                continue
            first = re.split(r"(?<!\\)\|", row)[1]  # `\|` is a | inside a cell
            for span in re.findall(r"`([^`]*)`", first):
                words = span.split()
                program = os.path.basename(words[0]) if words else ""
                if len(words) < 2 or program not in table:
                    continue
                if program == "relazy":
                    table[program].add(
                        tuple(w for w in words[1:3] if re.fullmatch(r"[a-z][a-z-]*", w)))
                else:  # info\|export
                    table[program].update((w,) for w in re.split(r"\\?\|", words[1]))
        relazy_leaves = []
        for program, named in table.items():
            leaves = self.command_tree((program,))
            if program == "relazy":
                relazy_leaves = leaves
            for leaf in leaves:
                if leaf not in named:
                    self.fail(f"README.md '## Tools': {program} --help has `{program} " +
                              " ".join(leaf) + "`, the table does not")
            for entry in sorted(named):
                if not any(leaf[:len(entry)] == entry for leaf in leaves):
                    self.fail(f"README.md '## Tools': the table has `{program} " +
                              " ".join(entry) + f"`, {program} --help does not")
            print(f"  {program} --help: {len(leaves)} commands "
                  f"({', '.join(' '.join(l) for l in leaves)}); the tools table names "
                  f"{len(named)}", flush=True)
        return relazy_leaves

    def check_help_defaults(self, leaves):
        """Every option that takes a value and is not required says its default: CLI11's
        TYPE=DEFAULT, or the word "default" in its description (for one that is not a value:
        "default: the recorded path")."""
        count = 0
        for leaf in leaves:
            sections = help_sections(help_text(self.a.build, ["relazy", *leaf]))
            for entry in sections.get("Options", []):
                names, type_name, default, required, desc = parse_option(entry)
                if "--help" in names or type_name is None:
                    continue  # a flag
                count += 1
                if default is not None or required or "default" in desc.lower():
                    continue
                self.fail(f"relazy {' '.join(leaf)} --help: {names[-1]} shows no default")
        print(f"  {count} options that take a value, in {len(leaves)} commands", flush=True)

    # ---- the commands and tests the prose names ---------------------------------------------

    def test_names(self):
        """{binary: [Suite.Test, ...]} of every build/test_* (gtest --gtest_list_tests)."""
        out = {}
        for name in sorted(os.listdir(self.a.build)):
            path = os.path.join(self.a.build, name)
            if not name.startswith("test_") or not os.access(path, os.X_OK) or \
                    os.path.isdir(path):
                continue
            r = subprocess.run([path, "--gtest_list_tests"], capture_output=True, text=True,
                               timeout=60)
            names, suite = [], ""
            for line in r.stdout.splitlines():
                if not line.strip() or line.startswith("Running main"):
                    continue
                if not line.startswith(" "):
                    suite = line.split("#")[0].strip()
                else:
                    names.append(suite + line.split("#")[0].strip())
            out[name] = names
        return out

    def check_references(self):
        """Every `build/NAME` the prose names is built; every --gtest_filter it gives, and every
        `Suite.Test` it cites, matches a test; every `src/...`, `tools/...` (a file or folder of
        the repository) it names is there."""
        tests = self.test_names()
        every = [n for names in tests.values() for n in names]
        cited = filtered = paths = 0

        def matches(pattern, names):
            positive = pattern.split("-")[0] if not pattern.startswith("-") else "*"
            return any(fnmatch.fnmatchcase(n, p) for p in positive.split(":") if p
                       for n in names)

        for doc in DOCS:
            with open(os.path.join(self.a.source, doc), encoding="utf-8") as f:
                text = prose(f.read())
            for span in re.findall(r"`([^`]+)`", text):
                span = " ".join(span.split())
                for name in re.findall(r"(?:^|[\s=])build/([A-Za-z0-9_.-]+)", span):
                    if not os.access(os.path.join(self.a.build, name), os.X_OK):
                        self.fail(f"{doc}: `{span}`: build/{name} is not built")
                        continue
                    m = re.search(r"--gtest_filter=(?:'([^']*)'|(\S+))", span)
                    if name.startswith("test_") and m:
                        filtered += 1
                        if not matches(m.group(1) or m.group(2), tests.get(name, [])):
                            self.fail(f"{doc}: `{span}`: no test of {name} matches the filter")
                for word in span.split():
                    if re.fullmatch(REPO_PATH, word):
                        paths += 1
                        if not os.path.exists(os.path.join(self.a.source, word.rstrip(",.;:)"))):
                            self.fail(f"{doc}: `{span}`: {word} is not in the repository")
                if re.fullmatch(r"[A-Z][a-z][A-Za-z0-9]*(/[A-Za-z0-9_]+)?\.[A-Za-z0-9_*]+(/[A-Za-z0-9_]+)?", span):
                    cited += 1
                    if not matches(span, every):
                        self.fail(f"{doc}: `{span}` names no test of build/test_*")
        print(f"  {sum(map(len, tests.values()))} tests in {len(tests)} binaries; "
              f"{filtered} --gtest_filter commands, {cited} test names and {paths} repository "
              "paths checked", flush=True)

    def check_config_keys(self):
        """Every `section.key` README.md names is a key relazy's configuration has: `relazy config
        check` on a file that sets it (to a value of no type) must not call it unknown."""
        with open(os.path.join(self.a.source, "README.md"), encoding="utf-8") as f:
            text = prose(f.read())
        sections = "robot|camera|gnss|can|tracker|safety|map|dead_reckoning|localization|" \
                   "runtime|joystick"
        keys = sorted(set(re.findall(rf"`((?:{sections})\.[a-z_0-9]+)`", text)))
        with tempfile.TemporaryDirectory(prefix="relazy-docs-keys.") as d:
            path = os.path.join(d, "key.yaml")
            for key in keys:
                section, name = key.split(".")
                with open(path, "w", encoding="utf-8") as f:
                    f.write(f"{section}:\n  {name}: [documented-key-check]\n")
                r = subprocess.run([os.path.join(self.a.build, "relazy"), "config", "check", path],
                                   capture_output=True, text=True, timeout=30)
                if "unknown key" in r.stdout + r.stderr:
                    self.fail(f"README.md: `{key}` is not a configuration key "
                              f"({(r.stdout + r.stderr).strip()})")
        print(f"  {len(keys)} configuration keys named in README.md", flush=True)

    # ---- all of it -------------------------------------------------------------------------

    def main(self):
        blocks = read_blocks(self.a.source)
        kinds = set(self.a.kinds.split(","))
        print("README examples (tests/docs/README.md):", flush=True)
        for b in blocks:
            label = b.kind if b.kind else "UNMARKED"
            print(f"  {label:9} {b.where():40} {b.first()[:60]}" +
                  (f"  -- {b.why}" if b.why else ""), flush=True)
        run = [b for b in blocks if b.kind in ("run", "shells", "synopsis")]
        print(f"{len(blocks)} blocks: {len(run)} marked to run or check, "
              f"{sum(b.kind == 'not run' for b in blocks)} not run", flush=True)
        for b in blocks:
            if b.kind is None:
                self.fail(f"{b.where()}: a code block without a marker: say whether it runs "
                          "(tests/docs/README.md)")
            elif b.kind not in ("run", "shells", "synopsis", "not run"):
                self.fail(f"{b.where()}: unknown marker '{b.marker}'")
            elif b.kind == "not run" and not b.why:
                self.fail(f"{b.where()}: 'not run' needs a reason")

        if "static" in kinds:
            print("relazy --help against README.md '## Tools':", flush=True)
            leaves = self.check_tools_table()
            if leaves:
                self.check_help_defaults(leaves)
            print("commands, tests, paths and configuration keys the prose names:", flush=True)
            self.check_references()
            self.check_config_keys()
            for b in blocks:
                if b.kind == "synopsis":
                    print(f"synopsis {b.where()}", flush=True)
                    self.run_synopsis(b)

        data = self.a.data if self.a.data and os.path.isdir(self.a.data) else None
        wanted = [b for b in blocks if (b.kind == "run" and "run" in kinds) or
                  (b.kind == "shells" and "shells" in kinds)]
        if self.a.block:
            for where in self.a.block:
                if where not in (b.where() for b in wanted):
                    self.fail(f"--block {where}: no {'/'.join(sorted(kinds))} block there")
            wanted = [b for b in wanted if b.where() in self.a.block]
        for b in wanted:
            if "needs-data" in b.args and not data:
                msg = f"{b.where()}: skipped: the shared data ({self.a.data}) is absent"
                self.skipped.append(msg)
                print("SKIP " + msg, flush=True)
                continue
            print(f"{b.kind} {b.where()}", flush=True)
            scratch = Scratch(self.a.source, self.a.build, data)
            try:
                (self.run_shells if b.kind == "shells" else self.run_block)(b, scratch)
            finally:
                if self.a.keep:
                    print(f"  kept {scratch.dir}")
                else:
                    scratch.close()

        print(f"{len(self.failures)} failed, {len(self.skipped)} skipped", flush=True)
        return 1 if self.failures else 0


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--source", default=os.path.dirname(os.path.dirname(here)),
                   help="the repository root (default: this script's)")
    p.add_argument("--build", required=True, help="the build directory with relazy, relazy-sim")
    p.add_argument("--data", default=os.environ.get("RELAZY_DATA_DIR"),
                   help="the shared data (default: $RELAZY_DATA_DIR, else SOURCE/../shared/data)")
    p.add_argument("--kinds", default="static,run,shells",
                   help="what to check: static (markers, tools table, --help, synopses), run, "
                        "shells (default: all)")
    p.add_argument("--keep", action="store_true", help="keep the scratch directories")
    p.add_argument("--block", action="append", metavar="DOC:LINE",
                   help="run only this block (as the listing names it; repeatable)")
    a = p.parse_args()
    a.source = os.path.abspath(a.source)
    a.build = os.path.abspath(a.build)
    if not a.data:
        a.data = os.path.join(a.source, "..", "shared", "data")
    a.data = os.path.abspath(a.data)
    for prog in PROGRAMS:
        if not os.access(os.path.join(a.build, prog), os.X_OK):
            p.error(f"{a.build}/{prog} is not built")
    return Runner(a).main()


if __name__ == "__main__":
    sys.exit(main())
