#!/usr/bin/env python3
"""Mutation testing of the test suites: does each small, realistic bug in the library make a suite fail?

Applies the mutations listed in tests/mutations/*.mut one at a time to a scratch copy of the working tree,
rebuilds the test suites each one names, runs them, and prints the score and the survivors. A tool for people,
not a CI step (a full run rebuilds suites once per mutation: tens of minutes on 2 cores).

    scripts/mutate.sh                         # every mutation in tests/mutations/*.mut
    scripts/mutate.sh --only dw-wg-pad-swap   # some, by id (comma-separated; a trailing * matches a prefix)
    scripts/mutate.sh --list tests/mutations/conv.mut --scratch /tmp/mut-conv
    scripts/mutate.sh --check                 # only check that every find string matches; builds nothing

How to write a mutation: tests/README.md, "Mutation testing".
"""
import argparse
import configparser
import fnmatch
import glob
import os
import shutil
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KEYS = {"file", "find", "replace", "suites", "why", "occurrence", "config", "equivalent"}
CONFIGS = {
    # name -> extra CMake arguments of that build (the default build is the project's: native, OpenMP on)
    "native": [],
    "portable": ["-DGATEDRCCB_NATIVE=OFF"],
    # the fp32 AVX-512 kernels emulated by SIMDe, for a CPU without AVX-512 (CMakeLists.txt, GATEDRCCB_EMULATE_AVX512)
    # (header-only: an emulated compiled component would rebuild every op's instances, emulated, per mutation)
    "avx512-emulated": ["-DGATEDRCCB_EMULATE_AVX512=ON", "-DGATEDRCCB_COMPILED=OFF"],
}


class Mutation:
    def __init__(self, source, ident, sec):
        unknown = set(sec.keys()) - KEYS
        if unknown:
            raise SystemExit(f"{source}: [{ident}]: unknown key(s) {sorted(unknown)}; known: {sorted(KEYS)}")
        for k in ("file", "find", "replace", "suites", "why"):
            if k not in sec:
                raise SystemExit(f"{source}: [{ident}]: missing key '{k}'")
        self.source, self.id = source, ident
        self.file = sec["file"]
        # Values are single lines; '\n' and '\t' in them stand for a newline and a tab.
        self.find = unescape(sec["find"])
        self.replace = unescape(sec["replace"])
        self.suites = sec["suites"].split()
        self.why = sec["why"]
        self.occurrence = int(sec.get("occurrence", "0"))
        self.config = sec.get("config", "native")
        self.equivalent = sec.get("equivalent", "")
        if self.config not in CONFIGS:
            raise SystemExit(f"{source}: [{ident}]: config '{self.config}' is not one of {sorted(CONFIGS)}")
        if self.find == self.replace:
            raise SystemExit(f"{source}: [{ident}]: find and replace are the same")

    def apply(self, text):
        """The mutated text, or raises ValueError saying why the find string does not select one place."""
        n = text.count(self.find)
        if n == 0:
            raise ValueError(f"'{self.find}' not found in {self.file}")
        if self.occurrence == 0:
            if n != 1:
                raise ValueError(f"'{self.find}' occurs {n} times in {self.file}; add 'occurrence = K' (1..{n})")
            k = 1
        else:
            if self.occurrence > n:
                raise ValueError(f"occurrence {self.occurrence} asked, '{self.find}' occurs {n} times")
            k = self.occurrence
        at = -1
        for _ in range(k):
            at = text.index(self.find, at + 1)
        return text[:at] + self.replace + text[at + len(self.find):]


def unescape(s):
    return s.replace("\\n", "\n").replace("\\t", "\t")


def load(paths):
    muts, seen = [], {}
    for p in paths:
        cp = configparser.ConfigParser(interpolation=None, delimiters=("=",), comment_prefixes=("#",),
                                       inline_comment_prefixes=None, strict=True, empty_lines_in_values=False)
        cp.optionxform = str
        with open(p, encoding="utf-8") as f:
            cp.read_file(f, source=p)
        for ident in cp.sections():
            if ident in seen:
                raise SystemExit(f"{p}: mutation id [{ident}] is also in {seen[ident]}")
            seen[ident] = p
            muts.append(Mutation(os.path.relpath(p, ROOT), ident, cp[ident]))
    return muts


def tree_files():
    """The working tree as git sees it: tracked files and untracked ones that are not ignored."""
    out = subprocess.run(["git", "-C", ROOT, "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                         check=True, capture_output=True).stdout
    return [f for f in out.decode().split("\0") if f and os.path.isfile(os.path.join(ROOT, f))]


def sync_tree(dst):
    """Copies the working tree to dst, rewriting only the files whose content differs (so a rebuild stays small)."""
    n = 0
    for rel in tree_files():
        s, d = os.path.join(ROOT, rel), os.path.join(dst, rel)
        with open(s, "rb") as f:
            data = f.read()
        if os.path.exists(d):
            with open(d, "rb") as f:
                if f.read() == data:
                    continue
        os.makedirs(os.path.dirname(d), exist_ok=True)
        with open(d, "wb") as f:
            f.write(data)
        n += 1
    return n


def run(cmd, log, timeout=None, env=None):
    with open(log, "ab") as f:
        f.write(("\n$ " + " ".join(cmd) + "\n").encode())
        f.flush()
        try:
            return subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, timeout=timeout, env=env).returncode
        except subprocess.TimeoutExpired:
            return "timeout"


class Builds:
    def __init__(self, scratch, suites, jobs, log):
        self.scratch, self.suites, self.jobs, self.log = scratch, sorted(suites), jobs, log
        self.configured = set()

    def dir(self, config):
        return os.path.join(self.scratch, "build-" + config)

    def build(self, config, suites):
        b = self.dir(config)
        if config not in self.configured:
            regex = "^(" + "|".join(self.suites) + ")$"
            gen = ["-G", "Ninja"] if shutil.which("ninja") and not os.path.exists(os.path.join(b, "Makefile")) else []
            rc = run(["cmake", "-S", os.path.join(self.scratch, "src"), "-B", b, *gen, "-DCMAKE_BUILD_TYPE=Release",
                      "-DGATEDRCCB_BUILD_TESTS=ON", "-DGATEDRCCB_BUILD_EXAMPLES=OFF", "-DGATEDRCCB_BUILD_BENCH=OFF",
                      "-DGATEDRCCB_TEST_FILTER=" + regex, *CONFIGS[config]], self.log)
            if rc != 0:
                raise SystemExit(f"mutate: configuring {b} failed; see {self.log}")
            self.configured.add(config)
        return run(["cmake", "--build", b, "--parallel", str(self.jobs), "--target",
                    *["test_" + s for s in suites]], self.log)

    def test(self, config, suite, timeout):
        env = dict(os.environ, OMP_NUM_THREADS="2", OMP_WAIT_POLICY="passive")
        exe = os.path.join(self.dir(config), "tests", "test_" + suite)
        return run([exe, "--abort-after=1", "--no-intro=true"], self.log, timeout=timeout, env=env)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--list", action="append", help="mutation file(s) (default: tests/mutations/*.mut)")
    ap.add_argument("--only", default="", help="comma-separated ids; 'prefix*' matches by prefix")
    ap.add_argument("--scratch", default=os.environ.get("MUTATE_SCRATCH", "/tmp/gatedrccb-mutate"),
                    help="scratch folder (the copy and its builds; reused between runs)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--timeout", type=int, default=600, help="seconds per suite run (longer counts as killed)")
    ap.add_argument("--check", action="store_true", help="only check that each mutation applies; build nothing")
    args = ap.parse_args()

    paths = args.list or sorted(glob.glob(os.path.join(ROOT, "tests", "mutations", "*.mut")))
    muts = load(paths)
    if args.only:
        pats = [p.strip() for p in args.only.split(",") if p.strip()]
        muts = [m for m in muts if any(fnmatch.fnmatchcase(m.id, p) for p in pats)]
    if not muts:
        raise SystemExit("mutate: no mutation selected")

    bad = []
    for m in muts:
        try:
            with open(os.path.join(ROOT, m.file), encoding="utf-8") as f:
                m.apply(f.read())
        except (OSError, ValueError) as e:
            bad.append(f"  [{m.id}] ({m.source}): {e}")
    if bad:
        print("mutate: these mutations do not apply to the working tree:\n" + "\n".join(bad))
        return 2
    if args.check:
        print(f"mutate: all {len(muts)} mutations apply")
        return 0

    scratch = os.path.abspath(args.scratch)
    src = os.path.join(scratch, "src")
    os.makedirs(src, exist_ok=True)
    log = os.path.join(scratch, "mutate.log")
    open(log, "w").close()
    changed = sync_tree(src)
    suites = {s for m in muts for s in m.suites}
    builds = Builds(scratch, suites, args.jobs, log)
    print(f"mutate: {len(muts)} mutations, suites {' '.join(sorted(suites))}; scratch {scratch} "
          f"({changed} files refreshed); log {log}", flush=True)

    if "native" in {m.config for m in muts} and os.path.exists("/proc/cpuinfo"):
        with open("/proc/cpuinfo") as f:
            if " avx512f" not in f.read():
                print("mutate: this CPU has no AVX-512, so the native build compiles no AVX-512 kernel: a mutation "
                      "of one needs 'config = avx512-emulated'", flush=True)

    # The unmutated suites must build and pass first, or no kill means anything.
    for config in sorted({m.config for m in muts}):
        need = sorted({s for m in muts if m.config == config for s in m.suites})
        t = time.time()
        if builds.build(config, need) != 0:
            raise SystemExit(f"mutate: the unmutated {config} build failed; see {log}")
        for s in need:
            rc = builds.test(config, s, args.timeout)
            if rc != 0:
                raise SystemExit(f"mutate: the unmutated suite {s} ({config}) fails (rc {rc}); see {log}")
        print(f"  baseline ({config}): {' '.join(need)} pass ({time.time() - t:.0f} s)", flush=True)

    results = []
    for i, m in enumerate(muts, 1):
        path = os.path.join(src, m.file)
        with open(path, encoding="utf-8") as f:
            original = f.read()
        t = time.time()
        try:
            with open(path, "w", encoding="utf-8") as f:
                f.write(m.apply(original))
            with open(log, "a") as f:
                f.write(f"\n===== [{m.id}] {m.file}: '{m.find}' -> '{m.replace}'\n")
            if builds.build(m.config, m.suites) != 0:
                status, by = "no-build", "the compiler"
            else:
                status, by = "survived", ""
                for s in m.suites:
                    rc = builds.test(m.config, s, args.timeout)
                    if rc != 0:
                        status, by = "killed", f"{s}" + (" (timeout)" if rc == "timeout" else "")
                        break
        finally:
            with open(path, "w", encoding="utf-8") as f:
                f.write(original)
        if m.equivalent and status == "survived":
            status = "equivalent"
        results.append((m, status, by))
        print(f"  [{i}/{len(muts)}] {status:10s} {m.id}" + (f"  by {by}" if by else "") +
              f"  ({time.time() - t:.0f} s)", flush=True)

    # Score: mutations that change behaviour (built, and not declared equivalent).
    scored = [r for r in results if r[1] in ("killed", "survived")]
    killed = [r for r in scored if r[1] == "killed"]
    with open(os.path.join(scratch, "results.tsv"), "w") as f:
        f.write("id\tstatus\tby\tfile\tsource\n")
        for m, st, by in results:
            f.write(f"{m.id}\t{st}\t{by}\t{m.file}\t{m.source}\n")
    print()
    print(f"mutate: score {len(killed)}/{len(scored)} killed"
          + (f" = {100.0 * len(killed) / len(scored):.1f} %" if scored else ""))
    for m, st, _ in results:
        if st == "survived":
            print(f"  SURVIVED [{m.id}] {m.file}: {m.why}")
    for m, st, _ in results:
        if st == "no-build":
            print(f"  did not compile (not scored; make it a behavioural change) [{m.id}] {m.file}")
    for m, st, _ in results:
        if st == "equivalent":
            print(f"  equivalent (not scored) [{m.id}]: {m.equivalent}")
    return 1 if any(st == "survived" for _, st, _ in results) else 0


if __name__ == "__main__":
    sys.exit(main())
