#!/usr/bin/env python3
"""Fails when a crate of the workspace declares a dependency its code never names.

For every `crates/*/Cargo.toml`, each entry of `[dependencies]` and `[dev-dependencies]` must be
named in that crate's Rust files (`src/`, `tests/`, `examples/`, `benches/`) as `name::` or
`use name` (with `-` read as `_`, and the library name where the package renames it). This is
what `cargo machete` checks; a script of a few lines instead, because CI would compile that tool
on every run. Entries of the root `[workspace.dependencies]` that no crate takes fail too. Usage: python3 scripts/check_deps.py (from the repository root); exit 1 on a finding.
"""
import pathlib
import re
import sys
import tomllib

root = pathlib.Path(__file__).resolve().parent.parent
lib_names = {}  # package name -> library name, for packages of this workspace that rename it
for manifest in root.glob("crates/*/Cargo.toml"):
    m = tomllib.loads(manifest.read_text())
    lib = m.get("lib", {}).get("name")
    if lib:
        lib_names[m["package"]["name"]] = lib

findings = []
for manifest in sorted(root.glob("crates/*/Cargo.toml")):
    crate = manifest.parent
    m = tomllib.loads(manifest.read_text())
    deps = {}
    for table in ("dependencies", "dev-dependencies"):
        deps.update({name: table for name in m.get(table, {})})
    for target in m.get("target", {}).values():
        deps.update({name: "target dependencies" for name in target.get("dependencies", {})})
    code = "\n".join(p.read_text() for d in ("src", "tests", "examples", "benches") for p in (crate / d).rglob("*.rs"))
    for name, table in deps.items():
        ident = lib_names.get(name, name).replace("-", "_")
        if not re.search(rf"\b{ident}::|\buse {ident}\b|extern crate {ident}\b", code):
            findings.append(f"{manifest.relative_to(root)}: [{table}] `{name}` is never used")
# Workspace dependencies no crate takes.
workspace = tomllib.loads((root / "Cargo.toml").read_text())["workspace"].get("dependencies", {})
taken = set()
for manifest in root.glob("crates/*/Cargo.toml"):
    m = tomllib.loads(manifest.read_text())
    for table in ("dependencies", "dev-dependencies"):
        taken.update(n for n, v in m.get(table, {}).items() if isinstance(v, dict) and v.get("workspace"))
findings += [f"Cargo.toml: [workspace.dependencies] `{n}` is taken by no crate" for n in workspace if n not in taken]
print("\n".join(findings) if findings else "check_deps: every dependency is used")
sys.exit(1 if findings else 0)
