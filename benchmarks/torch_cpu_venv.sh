#!/usr/bin/env bash
# Makes a Python virtual environment with a CPU-usable PyTorch for benchmarks/ppo_torch.py without
# the several GB of CUDA packages the PyPI wheel for Linux depends on.
#
#   bash benchmarks/torch_cpu_venv.sh target/torch-venv
#   target/torch-venv/bin/python benchmarks/ppo_torch.py --threads 2
#
# How: `pip install --no-deps torch` plus its pure-Python dependencies and the two small CUDA
# runtime libraries its CPU library links (cudart, cupti; a few MB). The other CUDA libraries are
# replaced by stub shared objects that carry their names, symbol versions and (empty) functions,
# so the dynamic loader is satisfied; no CPU code path calls them. ppo_torch.py opens the
# libraries with lazy binding (RTLD_LAZY), so unresolved GPU entry points are never looked up.
# `torch.cuda.is_available()` is False in this environment. Needs python3 (3.10+), gcc, binutils.
set -euo pipefail
VENV=${1:?usage: torch_cpu_venv.sh VENV_DIR [TORCH_VERSION]}
TORCH=${2:-2.16.0}
python3 -m venv "$VENV"
PIP="$VENV/bin/pip"
"$PIP" install -q --no-deps "torch==$TORCH"
"$PIP" install -q filelock sympy networkx jinja2 fsspec typing-extensions numpy
"$VENV/bin/python" - "$VENV" <<'PY'
import glob, os, re, subprocess, sys

venv = sys.argv[1]
site = glob.glob(os.path.join(venv, "lib", "python3*", "site-packages"))[0]
lib = os.path.join(site, "torch", "lib")
libs = glob.glob(os.path.join(lib, "*.so*"))


def run(*cmd):
    return subprocess.run(cmd, capture_output=True, text=True, check=True).stdout


# The CUDA major version the wheel was built for (libcudart.so.13 → 13).
needed = set(re.findall(r"Shared library: \[(\S+)\]", "".join(run("readelf", "-d", f) for f in libs)))
major = next(n.split(".so.")[1] for n in needed if n.startswith("libcudart.so."))
subprocess.run([os.path.join(venv, "bin", "pip"), "install", "-q", "--no-deps",
                f"nvidia-cuda-runtime=={major}.*", f"nvidia-cuda-cupti=={major}.*"], check=True)
for name in (f"libcudart.so.{major}", f"libcupti.so.{major}"):
    src = glob.glob(os.path.join(site, "nvidia", "**", name), recursive=True)[0]
    subprocess.run(["cp", src, os.path.join(lib, name)], check=True)

# Every needed library not in the wheel and not on the system gets a stub.
present = {os.path.basename(f) for f in glob.glob(os.path.join(lib, "*.so*"))}
ldconfig = run("/sbin/ldconfig", "-p")
missing = sorted(n for n in needed if n not in present and f"{n} " not in ldconfig)
versions, versioned = {}, {}
for f in libs:
    cur = None
    for line in run("readelf", "-V", f).splitlines():
        m = re.search(r"File: (\S+)", line)
        if m:
            cur = m.group(1)
            continue
        m = re.search(r"Name: (\S+)", line)
        if m and cur in missing:
            versions.setdefault(cur, set()).add(m.group(1))
defined, unversioned = set(), set()
system = ["libc.so.6", "libm.so.6", "libstdc++.so.6", "libgcc_s.so.1", "libgomp.so.1"]
system_paths = [line.split(" => ")[1] for line in ldconfig.splitlines()
                if " => " in line and line.split()[0] in system and "x86-64" in line]
for f in glob.glob(os.path.join(lib, "*.so*")) + system_paths:
    for line in run("nm", "-D", "--defined-only", f).splitlines():
        defined.add(line.split()[-1].split("@")[0])
for f in libs:
    for line in run("nm", "-D", "--undefined-only", f).splitlines():
        sym = line.split()[-1]
        if "@" in sym:
            s, v = sym.split("@", 1)
            versioned.setdefault(v.lstrip("@"), set()).add(s)
        else:
            unversioned.add(sym)
# Unversioned references nothing defines (e.g. the cuFile API) go into the first stub; the
# Python C API is the interpreter's own and is left alone.
loose = sorted(s for s in unversioned - defined
               if re.fullmatch(r"[A-Za-z_]\w*", s) and not s.startswith(("Py", "_Py")))
for i, name in enumerate(missing):
    funcs, script = set(), []
    for v in sorted(versions.get(name, {name})):
        syms = sorted(versioned.get(v, ()))
        funcs.update(syms)
        script.append(f"{v} {{ global: {' '.join(s + ';' for s in syms) or '*;'} }};")
    if i == 0:
        funcs.update(loose)
    tag = re.sub(r"\W", "_", name)
    src = "\n".join(f"void {s}(void) {{}}" for s in sorted(funcs)) + f"\nvoid torch_cpu_stub_{tag}(void) {{}}\n"
    c, vmap = os.path.join(lib, "stub.c"), os.path.join(lib, "stub.map")
    open(c, "w").write(src)
    open(vmap, "w").write("\n".join(script) + "\n")
    subprocess.run(["gcc", "-shared", "-fPIC", "-w", "-o", os.path.join(lib, name), f"-Wl,-soname,{name}",
                    f"-Wl,--version-script={vmap}", c], check=True)
    os.remove(c)
    os.remove(vmap)
print("stubbed:", " ".join(missing))
PY
"$VENV/bin/python" -c "
import os, sys
sys.setdlopenflags(os.RTLD_LAZY | os.RTLD_GLOBAL)
import torch
x = torch.randn(500, 256)
assert (x @ x.T).shape == (500, 500)
print('torch', torch.__version__, 'CPU capability', torch.backends.cpu.get_cpu_capability(), 'OK')
"
